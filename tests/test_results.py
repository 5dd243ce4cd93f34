"""The reproduction's run matrix and the results page rendered from run records."""

import json
from pathlib import Path

import pytest

from apps import eval as eval_app
from apps import train as train_app
from apps.results import main as results_main
from apps.results import run_all
from study.learned import Goal
from study.learned_doc import learned_parts
from study.reproduce import default_runs
from study.results_doc import RunRecord, load_records, render


def test_matrix_covers_the_issue_and_its_commands_parse() -> None:
    runs = default_runs(minutes=12, spread_minutes=4)
    names = {r.name for r in runs}
    assert {f"wargame3-{a}-s{s}" for a in ("maddpg", "mardpg") for s in (0, 1, 2)} <= names
    assert {"wargame4-maddpg-s0", "wargame4-mardpg-s0", "spread3-mardpg-s0",
            "wargame3-mardpg-s0-continued", "wargame4-mardpg-s0-continued",
            "wargame_po3-maddpg-s0", "wargame_po3-mardpg-s0"} <= names
    assert len(names) == len(runs)
    for run in runs:
        train = train_app.build_parser().parse_args(run.train_command()[1:])
        assert (train.algo, train.agents, train.seed) == (run.algo, run.agents, run.seed)
        if run.continues:   # resumes a finished run for the rest of the 30 minutes
            assert train.minutes == 30 - 12 and str(train.resume).endswith(
                f"{run.continues}/policy.pt")
        else:
            assert train.minutes == {"spread": 4, "wargame_po": 30}.get(run.scenario, 12)
            assert train.resume is None
        evaluated = eval_app.build_parser().parse_args(run.eval_command()[1:])
        assert evaluated.episodes == 1000


def record(results: Path, name: str, algo: str, seed: int, steps: float,
           arrivals: float) -> None:
    folder = results / name
    folder.mkdir(parents=True)
    run = {"scenario": "wargame", "agents": 3, "algo": algo, "seed": seed, "minutes": 10,
           "train_wall_s": 615.0, "train_command": f"acs-train --algo {algo}",
           "eval_command": "acs-eval x"}
    report = {"episodes": 1000, "success_rate": 0.25}
    for key, value in (("steps_per_episode", steps), ("arrivals_per_episode", arrivals),
                       ("detections_per_episode", 1.5), ("collisions_per_episode", 0.1)):
        report[key], report[f"{key}_ci95"] = value, 0.5
    (folder / "run.json").write_text(json.dumps(run))
    (folder / "eval.json").write_text(json.dumps(report))
    lines = [{"elapsed_s": 60.0 * i, "episodes": 40 * (i + 1), "arrivals": 0.5 * i,
              "mean_reward": -100.0 * (5 - i)}
             for i in range(5)]
    (folder / "progress.jsonl").write_text("".join(json.dumps(p) + "\n" for p in lines))


def test_page_puts_ours_beside_the_paper_and_judges_the_goal(tmp_path: Path) -> None:
    results, docs = tmp_path / "results", tmp_path / "docs"
    record(results, "wargame3-mardpg-s0", "mardpg", 0, 420.0, 2.5)
    record(results, "wargame3-mardpg-s1", "mardpg", 1, 600.0, 1.5)
    record(results, "wargame3-maddpg-s0", "maddpg", 0, 700.0, 2.0)
    assert [r.name for r in load_records(results)] == [
        "wargame3-maddpg-s0", "wargame3-mardpg-s0", "wargame3-mardpg-s1"]
    page = render(results, docs, "# Results").read_text()
    assert "| paper, fast-MARDPG | — | 429 | 2.23 |" in page
    assert "| ours, fast-MARDPG, seed 0 | 1000 | 420.0 ± 0.5 | 2.50 ± 0.50 |" in page
    # two seeds: mean 510 steps, interval 1.96 * sd / sqrt(2) = 1.96 * 127.3 / 1.414 = 176.4
    assert "mean of 2 seeds** | — | 510.0 ± 176.4 | 2.00 ± 0.98 |" in page
    assert ("fast-MARDPG, goal at most 429 steps and at least 2.23 arrivals: **reached** — "
            "best run (wargame3-mardpg-s0)") in page
    assert "wargame, 4 UAVs, fast-MARDPG: no run recorded yet." in page
    png = (docs / "figures" / "learning-wargame3.png").read_bytes()
    assert png.startswith(b"\x89PNG") and "figures/learning-wargame3.png" in page


def test_goal_not_reached_is_said(tmp_path: Path) -> None:
    results = tmp_path / "results"
    record(results, "wargame3-mardpg-s0", "mardpg", 0, 700.0, 2.5)
    page = render(results, tmp_path, "# R").read_text()
    assert "**not reached** — best run (wargame3-mardpg-s0) 700.0 steps, 2.50 arrivals" in page


@pytest.mark.parametrize("argv", [["--minutes", "0"], ["--only", "nonsense"]])
def test_bad_flags_are_refused(argv: list[str], capsys: pytest.CaptureFixture) -> None:
    try:
        status = results_main(argv)
    except SystemExit as done:   # argparse refuses a bad number itself
        status = done.code
    assert status == 2
    assert "acs-results: error" in capsys.readouterr().err


def test_reference_and_transfer_rows(tmp_path: Path) -> None:
    results = tmp_path / "results"
    record(results, "wargame3-maddpg-s0", "maddpg", 0, 700.0, 2.0)
    record(results, "wargame3-greedy", "greedy", 0, 200.0, 3.0)
    record(results, "wargame3-maddpg-s0-on-jsbsim", "maddpg", 0, 800.0, 1.5)
    for name, extra in (("wargame3-greedy", {}),
                        ("wargame3-maddpg-s0-on-jsbsim",
                         {"engine": "jsbsim", "source": "wargame3-maddpg-s0"})):
        run_path = results / name / "run.json"
        run = {k: v for k, v in json.loads(run_path.read_text()).items()
               if k != "train_command"}
        run_path.write_text(json.dumps({**run, **extra}))
        (results / name / "progress.jsonl").unlink()
    page = render(results, tmp_path, "# R").read_text()
    assert "| greedy scripted policy (reference, no learning) | 1000 | 200.0 ± 0.5 |" in page
    transfer = page.split("## Transfer")[1]
    assert "| wargame3-maddpg-s0 on the built-in engine | 1000 | 700.0 ± 0.5 |" in transfer
    assert "| wargame3-maddpg-s0 on the jsbsim engine | 1000 | 800.0 ± 0.5 |" in transfer
    # the transfer evaluation is not a wargame row of its own
    assert page.split("## wargame, 3 UAVs")[1].split("## Transfer")[0].count("seed 0 |") == 1


def test_a_failing_step_names_its_log(tmp_path: Path) -> None:
    from study.reproduce import run_logged

    log = tmp_path / "run" / "reproduce.log"
    with pytest.raises(RuntimeError, match=r"missing: acs-eval failed \(exit 2\); see .*log"):
        run_logged(["acs-eval", str(tmp_path / "no.pt")], log, "missing: acs-eval")
    assert "acs-eval: error" in log.read_text()


def flown_record(results: Path, source: str, seed: int, version: int, steps: float,
                 arrivals: float) -> str:
    group = source.rsplit("-s", 1)[0]
    name = f"{group}-shield{version}-flown-s{seed}"
    record(results, name, "maddpg", seed, steps, arrivals)
    run_path = results / name / "run.json"
    run = json.loads(run_path.read_text())
    run.update(source=source, flight={"shield_margin_m": 250.0, "shield_version": version},
               note="n.")
    run_path.write_text(json.dumps(run))
    return name


def test_a_policy_flown_with_other_options_gets_its_own_section(tmp_path: Path) -> None:
    results, docs = tmp_path / "results", tmp_path / "docs"
    record(results, "wargame3-maddpg-s2", "maddpg", 2, 450.0, 2.8)
    flown_record(results, "wargame3-maddpg-s2", 2, 1, 515.0, 2.78)
    text = render(results, docs, "# Results").read_text()
    table_1, flown = text.split("## Flown with another radar shield")
    assert "seed 2 | 1000 | 450.0" in table_1 and "515.0" not in table_1
    assert ("| wargame3-maddpg-s2 flown with `shield_margin_m=250`, `shield_version=1` | 1000 "
            "| 515.0") in flown
    assert "| wargame3-maddpg-s2 as trained | 1000 | 450.0" in flown


def test_flown_seeds_get_a_mean_row_and_count_for_the_goals(tmp_path: Path) -> None:
    results, docs = tmp_path / "results", tmp_path / "docs"
    for seed, steps in enumerate((500.0, 600.0, 700.0)):
        flown_record(results, f"wargame3-maddpg-shield-full-s{seed}", seed, 2, steps, 2.9)
    text = render(results, docs, "# Results").read_text()
    flown = text.split("## Flown with another radar shield")[1]
    assert "| **`wargame3-maddpg-shield-full-shield2-flown`, mean of 3 seeds** | — | 600.0" \
        in flown
    assert "best flown group `wargame3-maddpg-shield-full-shield2-flown`, mean of 3 seed(s)" \
        in text


def test_a_goal_is_reached_only_by_three_seeds(tmp_path: Path) -> None:
    results, docs = tmp_path / "results", tmp_path / "docs"
    for seed in range(3):
        flown_record(results, f"wargame3-maddpg-shield-full-s{seed}", seed, 2, 600.0, 2.5)
    lucky = flown_record(results, "wargame3-maddpg-s2", 2, 2, 400.0, 2.95)
    report = json.loads((results / lucky / "eval.json").read_text())
    (results / lucky / "eval.json").write_text(json.dumps({**report, "success_rate": 0.9}))
    goals = render(results, docs, "# Results").read_text().split("### Goals")[1]
    line = next(x for x in goals.splitlines() if x.startswith("- wargame, 3 UAVs"))
    assert "**not reached** — best flown group `wargame3-maddpg-shield2-flown`, mean of 1" in line
    assert "best with 3 seeds: flown group `wargame3-maddpg-shield-full-shield2-flown`" in line


def test_without_a_terminal_each_finished_run_is_a_plain_line(
        tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    runs = default_runs(minutes=12, spread_minutes=4)[:2]
    report = {"steps_per_episode": 200.0, "arrivals_per_episode": 3.0,
              "detections_per_episode": 0.1}
    run_all(runs, tmp_path, 1, lambda run, results: report)
    err = capsys.readouterr().err
    assert "reproduction: 1/2 runs done" in err and "reproduction: 2/2 runs done" in err
    assert "\r" not in err and "run/s" not in err       # no progress bar in a log file


def alone_record(algo: str, seed: int, success: float) -> RunRecord:
    """A learned-only run of the 3-UAV wargame with the given success rate."""
    report = {"episodes": 1000, "success_rate": success}
    for key, value in (("steps_per_episode", 240.0), ("arrivals_per_episode", 3.0),
                       ("detections_per_episode", 0.1), ("collisions_per_episode", 0.1)):
        report[key], report[f"{key}_ci95"] = value, 0.5
    run = {"scenario": "wargame", "agents": 3, "algo": algo, "seed": seed,
           "variant": "alone-ego-teach"}
    return RunRecord(f"wargame3-{algo}-alone-ego-teach-s{seed}", run, report,
                     [{"updates": 100, "elapsed_s": 60.0, "episodes": 200, "arrivals": 3.0}],
                     {**report, "episodes": 200})


def test_learned_goals_are_judged_on_three_seeds_and_each_group_says_what_it_changes() -> None:
    records = [*(alone_record("maddpg", s, 0.9) for s in range(3)),
               *(alone_record("mardpg", s, 0.95) for s in range(2))]
    goals = [Goal("wargame", 3, "mardpg", success=0.8), Goal("wargame", 3, "maddpg",
                                                             success=0.8)]
    changes = {"wargame3-maddpg-alone-ego-teach": "no memory",
               "wargame3-mardpg-alone-ego-teach": "memory"}
    text = "\n".join(learned_parts(records, goals, changes))
    assert "- wargame3, mardpg (best group `wargame3-mardpg-alone-ego-teach`, 2 seeds): " \
        "95.0% success" in text and "**not judged**: 2 of 3 seeds run" in text
    assert "- wargame3, maddpg (best group `wargame3-maddpg-alone-ego-teach`, 3 seeds): " \
        "90.0% success, 240.0 steps, 3.00 arrivals — **reached**" in text
    assert "- `wargame3-maddpg-alone-ego-teach`: no memory" in text
    assert "- `wargame3-mardpg-alone-ego-teach`: memory" in text
