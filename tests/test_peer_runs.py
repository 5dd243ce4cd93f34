"""The TorchRL peers' runs: their commands, and their place on the page."""

import json
from pathlib import Path

from test_results import record

from apps import demo as demo_app
from apps.results import main as results_main
from study.peer_runs import PeerRun, peer_runs
from study.peers import torchrl_train
from study.reproduce import reference_command
from study.results_doc import render


def test_peers_train_for_the_issues_budget_and_are_evaluated_as_the_references() -> None:
    runs = peer_runs()
    assert [r.name for r in runs] == ["wargame3-torchrl-mappo-s0", "wargame3-torchrl-maddpg-s0"]
    for run in runs:
        train = torchrl_train.build_parser().parse_args(run.train_command()[3:])
        assert (train.algo, train.minutes, train.seed, train.agents) == (run.algo, 30.0, 0, 3)
        assert str(train.out) == str(run.out)
        flown = demo_app.build_parser().parse_args(run.eval_command()[1:])
        reference = demo_app.build_parser().parse_args(reference_command("wargame", 3)[1:])
        same = ("scenario", "agents", "episodes", "worlds", "seed", "record")
        assert [getattr(flown, k) for k in same] == [getattr(reference, k) for k in same]
        assert flown.policy.endswith(f"{run.name}/actor.ts")


def peer_record(results: Path, run: PeerRun, success: float) -> None:
    """A recorded peer run: ``run.json`` names the library, the progress its env steps."""
    record(results, run.name, f"torchrl-{run.algo}", run.seed, 990.0, 0.4)
    folder = results / run.name
    meta = json.loads((folder / "run.json").read_text())
    (folder / "run.json").write_text(json.dumps({**meta, "library": "torchrl",
                                                 "train_wall_s": 1805.0}))
    report = json.loads((folder / "eval.json").read_text())
    (folder / "eval.json").write_text(json.dumps({**report, "success_rate": success}))
    (folder / "progress.jsonl").write_text(json.dumps({"frames": 123456, "iterations": 20})
                                           + "\n")


def test_the_page_sets_the_peers_beside_ours_and_keeps_them_out_of_table_1(
        tmp_path: Path) -> None:
    results, docs = tmp_path / "results", tmp_path / "docs"
    record(results, "wargame3-maddpg-s0", "maddpg", 0, 700.0, 2.0)
    mappo, maddpg = peer_runs()
    peer_record(results, mappo, 0.012)
    peer_record(results, maddpg, 0.0)
    page = render(results, docs, "# Results").read_text()
    table_1 = page.split("## wargame, 3 UAVs")[1].split("## ")[0]
    assert "TorchRL" not in table_1 and "ours, MADDPG, seed 0" in table_1
    peers = page.split("## Peers")[1].split("## ")[0]
    assert "| TorchRL MAPPO, seed 0 | 1000 | 990.0 ± 0.5 | 0.40 ± 0.50 |" in peers
    assert "| 1.2% | 30.1 |" in peers and "| TorchRL MADDPG, seed 0 |" in peers
    assert "| ours, MADDPG, Table-1 run, 12 min, seed 0 | 1000 | 700.0 ± 0.5 |" in peers
    assert "`wargame3-torchrl-mappo-s0`: 123,456 env steps, 20 iterations in 30.1 min" in peers


def test_without_peer_records_the_page_has_no_peers_section(tmp_path: Path) -> None:
    results = tmp_path / "results"
    record(results, "wargame3-maddpg-s0", "maddpg", 0, 700.0, 2.0)
    assert "## Peers" not in render(results, tmp_path / "docs", "# Results").read_text()


def test_peers_refuse_an_unknown_run(capsys) -> None:
    assert results_main(["--peers", "--only", "wargame3-maddpg-s0"]) == 2
    assert "--peers knows only" in capsys.readouterr().err
