"""``bench.scaling_bench`` on a tiny grid: the JSON, the plot, skipped cases and bad flags.

Nothing here depends on how fast anything is, only on what is measured and reported.
"""

from __future__ import annotations

import functools
import json
from pathlib import Path

import pytest

from acs_bridge.stepper import Stepper
from apps import bench as acs_bench
from bench import scaling_bench
from bench.scaling_bench import MEMORY_FACTOR, PHASES, frame_cap, main, measure_case

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def limit_between(small: tuple[int, int], large: tuple[int, int]) -> float:
    """A ``--memory-mib`` that admits case ``small`` (K, N) and skips case ``large``."""
    need = [MEMORY_FACTOR * frame_cap(k, n, None) / 2**20 for k, n in (small, large)]
    assert need[0] < need[1]
    return sum(need) / 2


def test_tiny_grid_writes_json_plot_and_tables(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    out, plot = tmp_path / "scaling.json", tmp_path / "scaling.png"
    limit = limit_between((1, 4), (4, 3))   # every K = 1 case fits, every K = 4 one does not
    argv = ["--worlds", "1", "4", "--agents", "3", "4", "--budget", "0.02",
            "--memory-mib", str(limit), "--out", str(out), "--plot", str(plot)]
    assert main(argv) == 0
    doc = json.loads(out.read_text())
    assert doc["command"][-len(argv):] == argv and doc["budget_s"] == 0.02
    assert doc["machine"]["cpu_count"] and len(doc["load_average"]["start"]) == 3
    assert doc["versions"]["numba"] != "not installed" and doc["kernel"] == "numba"
    assert [(c["worlds"], c["agents"]) for c in doc["cases"]] == [(1, 3), (1, 4), (4, 3), (4, 4)]
    for case in doc["cases"][:2]:
        assert case["skipped"] is None and set(case["phases"]) == set(PHASES)
        for stats in case["phases"].values():
            assert stats["calls"] >= scaling_bench.LEAST_CALLS
            assert 0 < stats["min_us"] <= stats["median_us"]
            assert stats["min_ns_per_agent_step"] == pytest.approx(
                stats["min_us"] * 1e3 / case["uavs"], rel=1e-3)
        assert 0 < case["frame_bytes"] <= case["frame_cap_bytes"]
        assert case["tick"]["agent_steps_per_s"] > 0
    skipped = [(s["worlds"], s["agents"]) for s in doc["skipped"]]
    assert skipped == [(4, 3), (4, 4)]
    assert all("--memory-mib" in s["reason"] for s in doc["skipped"])
    assert plot.read_bytes().startswith(PNG_MAGIC)
    assert not list(tmp_path.glob(".*.tmp")), "a temporary file was left behind"
    printed = capsys.readouterr()
    assert "| K \\ N | 3 | 4 |" in printed.out and "| 4 | skipped | skipped |" in printed.out
    assert "K=4 N=3: skipped: needs about" in printed.err
    assert f"- K=4 N=3: {doc['skipped'][0]['reason']}" in printed.out


def test_a_scenario_that_cannot_be_laid_out_is_skipped_with_its_reason() -> None:
    case = measure_case(4, 64, scaling_bench.Grid(budget_s=0.01, max_targets=None),
                        float("inf"))
    assert case["skipped"].startswith("scenario cannot be laid out: cannot place")
    assert "phases" not in case


def test_no_timed_step_is_an_auto_reset() -> None:
    engine, velocity, direction = scaling_bench.build("numba", 2, 3, None)
    before = scaling_bench.steady(Stepper(engine, "bench"))
    for _ in range(2 * engine.info.max_steps + 2):   # two episode ends
        before()
        assert not engine.step(velocity, direction).reset.any()
    assert engine.worlds.episode.max() == 0   # every new episode came from the untimed reset


def test_a_failure_exits_1_with_a_message(monkeypatch: pytest.MonkeyPatch,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    def broken(*_: object) -> None:
        raise RuntimeError("kernel exploded")
    monkeypatch.setattr(scaling_bench, "measure_case", broken)
    assert main(["--worlds", "1", "--agents", "3"]) == 1
    assert "scaling_bench: failed: RuntimeError: kernel exploded" in capsys.readouterr().err


@pytest.mark.parametrize("flags", [
    ("--budget", "0"), ("--budget", "nan"), ("--worlds", "0"), ("--agents", "x"),
    ("--worlds",), ("--max-targets", "-1"), ("--memory-mib", "-1"), ("--bogus",),
    ("--out", "/no/such/folder/s.json"), ("--plot", "."),
])
def test_bad_flags_exit_2(flags: tuple[str, ...]) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(list(flags))
    assert exit_.value.code == 2


def test_acs_bench_scaling_hook(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    plot = tmp_path / "grid.png"
    args = acs_bench.parse_args(["--quick", "--scaling-plot", str(plot)])
    assert args.scaling and not acs_bench.parse_args(["--quick"]).scaling
    monkeypatch.setattr(scaling_bench, "Grid",
                        functools.partial(scaling_bench.Grid, worlds=(1,), agents=(3,)))
    run = acs_bench.Run()
    acs_bench._scaling(run, args)
    doc = acs_bench.report(args, run)
    assert doc["scaling"]["budget_s"] == acs_bench.QUICK["seconds"]
    assert doc["scaling"]["command"][0] == "acs-bench" and doc["scaling"]["cases"][0]["tick"]
    assert plot.read_bytes().startswith(PNG_MAGIC)
    assert "scaling" not in acs_bench.report(acs_bench.parse_args(["--quick"]), acs_bench.Run())


def test_acs_bench_refuses_a_bad_scaling_plot_path(tmp_path: Path) -> None:
    with pytest.raises(SystemExit) as exit_:
        acs_bench.parse_args(["--scaling-plot", str(tmp_path)])
    assert exit_.value.code == 2
