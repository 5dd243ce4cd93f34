"""Flown runs: a trained checkpoint behind another radar shield, recorded and shipped like a run."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from agents.learn.checkpoint import load_checkpoint, sidecar_path
from study.flown import FlownRun, flown_runs, source_checkpoint, write_flown_copy

ROOT = Path(__file__).resolve().parents[1]
SHIPPED_3 = ROOT / "policies" / "wargame3-maddpg" / "policy.pt"


def test_names_follow_the_source_group_and_the_shield() -> None:
    run = FlownRun("wargame3-maddpg-shield-full", 1, "wargame", 3, "maddpg", 2)
    assert run.source == "wargame3-maddpg-shield-full-s1"
    assert run.group == "wargame3-maddpg-shield-full-shield2-flown"
    assert run.name == "wargame3-maddpg-shield-full-shield2-flown-s1"
    assert run.flight == {"shield_margin_m": 250.0, "shield_version": 2}
    short = FlownRun("wargame3-maddpg", 2, "wargame", 3, "maddpg", 2, 450.0)
    assert short.name == "wargame3-maddpg-shield2-look450-flown-s2"
    assert short.flight["shield_lookahead_m"] == 450.0
    command = short.eval_command(Path("x.pt"))
    assert command[:4] == ["acs-eval", "x.pt", "--flight", "actor"]
    assert command[command.index("--shield-lookahead") + 1] == "450"
    homed = FlownRun("wargame3-maddpg", 2, "wargame", 3, "maddpg", 2, 450.0, 1000.0)
    assert homed.name == "wargame3-maddpg-shield2-look450-home1000-flown-s2"
    assert homed.flight["homing_m"] == 1000.0
    command = homed.eval_command(Path("x.pt"))
    assert command[command.index("--homing") + 1] == "1000"
    names = [r.name for r in flown_runs()]
    assert len(names) == len(set(names))
    assert "wargame3-maddpg-shield1-flown-s2" in names   # the recorded first-shield row


def test_the_source_is_the_run_checkpoint_else_the_shipped_one_naming_it(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    run = FlownRun("wargame3-maddpg", 2, "wargame", 3, "maddpg", 2)
    policies = tmp_path / "policies"
    with pytest.raises(RuntimeError, match="no checkpoint of wargame3-maddpg-s2"):
        source_checkpoint(run, policies=policies)
    (policies / "wargame3-maddpg").mkdir(parents=True)
    (policies / "wargame3-maddpg" / "origin.json").write_text(
        json.dumps({"run": "wargame3-maddpg-s2"}))
    assert source_checkpoint(run, policies=policies) == \
        policies / "wargame3-maddpg" / "policy.pt"
    own = Path("runs/results/wargame3-maddpg-s2/policy.pt")
    own.parent.mkdir(parents=True)
    own.write_bytes(b"")
    assert source_checkpoint(run, policies=policies) == own


def test_the_shipped_copy_records_the_flight_it_was_evaluated_with(tmp_path: Path) -> None:
    run = FlownRun("wargame3-maddpg", 2, "wargame", 3, "maddpg", 1, homing_m=800.0)
    out = write_flown_copy(SHIPPED_3, tmp_path / run.name / "policy.pt", run)
    copy = load_checkpoint(out)
    assert copy.flight.shield_margin_m == 250.0 and copy.flight.shield_version == 1
    assert copy.flight.homing_m == 800.0
    assert json.loads(sidecar_path(out).read_text())["flight"] == run.flight


def test_every_flown_entry_of_the_data_file_is_a_run(tmp_path: Path) -> None:
    data = tmp_path / "flown.toml"
    data.write_text('[[flown]]\nsource = "wargame3-maddpg"\nseeds = [0, 2]\n'
                    'scenario = "wargame"\nagents = 3\nalgo = "maddpg"\n'
                    'shield_version = 2\nhoming_m = 700\nwhy = "a test"\n')
    runs = flown_runs(data)
    assert [r.name for r in runs] == ["wargame3-maddpg-shield2-home700-flown-s0",
                                      "wargame3-maddpg-shield2-home700-flown-s2"]
