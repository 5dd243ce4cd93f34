"""Flown runs: a trained checkpoint behind another radar shield, recorded and shipped like a run."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from agents.learn.checkpoint import load_checkpoint, sidecar_path
from study.flown import FlownRun, flown_runs, source_checkpoint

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
    assert short.save_command(Path("x.pt"))[-2:] == ["--lookahead", "450"]
    homed = FlownRun("wargame3-maddpg", 2, "wargame", 3, "maddpg", 2, 450.0, 1000.0)
    assert homed.name == "wargame3-maddpg-shield2-look450-home1000-flown-s2"
    assert homed.flight["homing_m"] == 1000.0
    assert homed.save_command(Path("x.pt"))[-4:] == ["--lookahead", "450", "--homing", "1000"]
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


def test_the_save_command_writes_a_copy_flown_behind_the_shield(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    source = tmp_path / "source.pt"
    shutil.copy(SHIPPED_3, source)
    shutil.copy(sidecar_path(SHIPPED_3), sidecar_path(source))
    run = FlownRun("wargame3-maddpg", 2, "wargame", 3, "maddpg", 1, homing_m=800.0)
    command = run.save_command(source)
    assert command[:3] == ["python", "-m", "study.shield_probe"]
    done = subprocess.run([sys.executable, *command[1:]], capture_output=True, text=True,
                          cwd=tmp_path, env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert done.returncode == 0, done.stderr
    copy = load_checkpoint(tmp_path / "runs" / "results" / run.name / "policy.pt")
    assert copy.hparams.shield_margin_m == 250.0 and copy.hparams.shield_version == 1
    assert copy.hparams.homing_m == 800.0
