"""The per-phase lockstep budget: marks merge into ticks, placements pin and restore, and one
tiny real run (a traced server child, a real client over Zenoh) fills every phase."""

from __future__ import annotations

import json
import os

import pytest

from bench import lockstep_budget
from bench.placement import placed
from bench.tracing import PHASES, ticks

ORDER = [PHASES[0][0], *(phase[1] for phase in PHASES)]


def _tick(start: float) -> list[tuple[str, float]]:
    return [(name, start + i * 1e-6) for i, name in enumerate(ORDER)]


def test_marks_of_two_processes_merge_into_ticks_in_order() -> None:
    server = [m for m in _tick(1.0) + _tick(2.0) if m[0].startswith(("cmd_c", "step"))]
    client = [m for m in _tick(1.0) + _tick(2.0) if not m[0].startswith(("cmd_c", "step"))]
    rows = ticks(server + client)
    assert rows.shape == (2, len(ORDER))
    assert (rows[:, 1:] > rows[:, :-1]).all()


def test_a_tick_missing_a_mark_or_out_of_order_is_left_out() -> None:
    missing = [m for m in _tick(1.0) if m[0] != "frame_read"]
    swapped = _tick(2.0)
    swapped[3], swapped[4] = (swapped[3][0], swapped[4][1]), (swapped[4][0], swapped[3][1])
    rows = ticks(missing + swapped + _tick(3.0) + [("frame_read", 3.5)])  # extra call ignored
    assert rows.shape == (1, len(ORDER))
    assert rows[0, 0] == pytest.approx(3.0)


@pytest.mark.parametrize("name", ["same", "split"])
def test_a_placement_pins_and_then_restores_the_affinity(name: str) -> None:
    before = os.sched_getaffinity(0)
    if name == "split" and len(before) < 2:
        pytest.skip("needs two CPUs")
    with placed(name) as where:
        where.pin_client()
        assert os.sched_getaffinity(0) == where.client
        assert (where.client == where.server) == (name == "same")
    assert os.sched_getaffinity(0) == before


def test_an_unknown_placement_is_refused() -> None:
    with pytest.raises(ValueError, match="placement"), placed("everywhere"):
        pass


def test_bad_flags_exit_2() -> None:
    with pytest.raises(SystemExit) as stop:
        lockstep_budget.main(["--ticks", "0"])
    assert stop.value.code == 2


def test_a_real_run_fills_every_phase(tmp_path, capsys) -> None:
    out = tmp_path / "budget.json"
    assert lockstep_budget.main(["--ticks", "60", "--no-pingpong", "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["complete_ticks"] >= 30
    assert [p["phase"] for p in doc["phases"]] == [label for _, _, label in PHASES]
    assert all(p["p50_us"] >= 0 for p in doc["phases"])
    assert sum(p["mean_us"] for p in doc["phases"]) == pytest.approx(doc["tick_mean_us"])
    assert 0 < doc["tick_p50_us"] < 1e6
    assert "server: engine step" in capsys.readouterr().out
