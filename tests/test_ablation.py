"""The ablation: its runs parse as commands, stay apart from Table 1, and render."""

import json
from pathlib import Path

from test_results import record

from agents.learn.overrides import parse_sets
from apps import eval as eval_app
from apps import train as train_app
from study.ablation import FULL, VARIANTS, ablation_runs
from study.reproduce import default_runs
from study.results_doc import load_records, render


def test_variant_runs_have_their_own_names_and_commands() -> None:
    runs = ablation_runs(minutes=6, full_minutes=30)
    names = [r.name for r in runs]
    assert len(set(names)) == len(names)
    assert not set(names) & {r.name for r in default_runs()}
    for best in FULL:
        assert f"wargame3-maddpg-{best}-full-s2" in names
        assert f"wargame4-maddpg-{best}-full-s0" in names
    for run in runs:
        train = train_app.build_parser().parse_args(run.train_command()[1:])
        assert parse_sets(train.set).items() >= parse_sets(run.sets).items()
        assert train.minutes == (30 if run.variant.endswith("-full") else 6)
        assert train.scenario == (run.scenario_file or "wargame")
        evaluated = eval_app.build_parser().parse_args(run.eval_command()[1:])
        assert evaluated.episodes == (1000 if run.variant.endswith("-full") else 200)
        assert evaluated.scenario in (None, "wargame")
    assert {v.name for v in VARIANTS} <= {r.variant for r in runs}


def _variant(results: Path, name: str, variant: str, agents: int, seed: int,
             success: float) -> None:
    record(results, name, "maddpg", seed, 300.0, 2.95)
    run_path, eval_path = results / name / "run.json", results / name / "eval.json"
    run = json.loads(run_path.read_text())
    run.update(variant=variant, sets=["demo_worlds=4"], agents=agents, load="alone")
    run_path.write_text(json.dumps(run))
    report = json.loads(eval_path.read_text())
    report["success_rate"] = success
    eval_path.write_text(json.dumps(report))


def test_page_has_the_ablation_apart_from_table_1(tmp_path: Path) -> None:
    results, docs = tmp_path / "results", tmp_path / "docs"
    record(results, "wargame3-maddpg-s0", "maddpg", 0, 700.0, 2.0)
    _variant(results, "wargame3-maddpg-base-s0", "base", 3, 0, 0.1)
    best = FULL[0]
    for seed in (0, 1, 2):
        _variant(results, f"wargame3-maddpg-{best}-full-s{seed}", f"{best}-full", 3, seed, 0.9)
    assert len(load_records(results)) == 5
    text = render(results, docs, "# Results").read_text()
    table_1 = text.split("## Learned policies that avoid the radars")[0]
    assert "base" not in table_1 and table_1.count("| ours, MADDPG, seed 0 |") == 1
    assert "wargame, 3 UAVs, goal success >= 80%" in text and "**reached**" in text
    assert "wargame, 4 UAVs" in text and "no full run recorded" in text
    assert "mean of 3 seeds" in text and "- `base`: trained alone." in text


def test_a_goal_is_reached_by_any_three_seed_group_that_meets_all_of_it(tmp_path: Path) -> None:
    results, docs = tmp_path / "results", tmp_path / "docs"
    fast, slow = FULL[0], FULL[1]
    for seed in (0, 1, 2):
        _variant(results, f"wargame3-maddpg-{fast}-full-s{seed}", f"{fast}-full", 3, seed, 0.85)
        _variant(results, f"wargame3-maddpg-{slow}-full-s{seed}", f"{slow}-full", 3, seed, 0.95)
        eval_path = results / f"wargame3-maddpg-{slow}-full-s{seed}" / "eval.json"
        report = json.loads(eval_path.read_text())
        report["steps_per_episode"] = 500.0          # over the goal's 429
        eval_path.write_text(json.dumps(report))
    line = next(t for t in render(results, docs, "# Results").read_text().splitlines()
                if t.startswith("- wargame, 3 UAVs, goal success"))
    assert "**reached**" in line
    assert f"best variant `{slow}-full`" in line
    assert f"that reach it: variant `{fast}-full`, mean of 3 seed(s): 85.0% success" in line
