"""Shipping: the best success rate of each task is what the main job flies."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from agents.learn.checkpoint import sidecar_path
from study.reproduce import RUNS_DIR, Run, ship_best


def _evaluated(results: Path, run: Run, success: float, arrivals: float) -> None:
    (results / run.name).mkdir(parents=True)
    (results / run.name / "eval.json").write_text(json.dumps(
        {"success_rate": success, "arrivals_per_episode": arrivals,
         "steps_per_episode": 400.0}))
    checkpoint = RUNS_DIR / run.name / "policy.pt"
    checkpoint.parent.mkdir(parents=True)
    checkpoint.write_bytes(run.name.encode())
    sidecar_path(checkpoint).write_text("{}")


def test_success_beats_arrivals_and_a_better_shipped_task_is_kept(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    results, policies = tmp_path / "results", tmp_path / "policies"
    plain = Run("wargame", 3, "maddpg", 0, 12.0)
    shielded = Run("wargame", 3, "maddpg", 0, 30.0, variant="shield-full")
    _evaluated(results, plain, success=0.08, arrivals=2.9)
    _evaluated(results, shielded, success=0.80, arrivals=2.8)
    shipped = ship_best([plain, shielded], results, policies)
    assert shipped == {plain.group: plain.name, shielded.group: shielded.name}
    assert json.loads((policies / "best.json").read_text()) == {"wargame3": shielded.group}
    assert (policies / shielded.group / "policy.pt").read_bytes() == shielded.name.encode()

    worse = Run("wargame", 3, "maddpg", 0, 30.0, variant="route-full")
    _evaluated(results, worse, success=0.01, arrivals=1.2)
    ship_best([worse], results, policies)   # shipped as its group, but not the task's best
    assert json.loads((policies / "best.json").read_text()) == {"wargame3": shielded.group}


def test_winners_only_ships_just_the_group_that_beats_the_task_best(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    results, policies = tmp_path / "results", tmp_path / "policies"
    plain = Run("wargame", 3, "maddpg", 0, 12.0)
    _evaluated(results, plain, success=0.08, arrivals=2.9)
    ship_best([plain], results, policies)
    weak = Run("wargame", 3, "maddpg", 0, 30.0, variant="route-full")
    good = Run("wargame", 3, "maddpg", 0, 30.0, variant="shield-full")
    best = Run("wargame", 3, "maddpg", 0, 30.0, variant="shield2-full")
    _evaluated(results, weak, success=0.01, arrivals=1.2)
    _evaluated(results, good, success=0.60, arrivals=2.5)
    _evaluated(results, best, success=0.75, arrivals=2.6)
    assert ship_best([weak, good, best], results, policies, winners_only=True) == \
        {best.group: best.name}
    assert not (policies / weak.group).exists() and not (policies / good.group).exists()
    assert json.loads((policies / "best.json").read_text()) == {"wargame3": best.group}
    assert ship_best([good], results, policies, winners_only=True) == {}   # no better now
