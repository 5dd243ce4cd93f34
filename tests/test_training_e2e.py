"""End to end: acs-train (server, agent and trainer as real processes over Zenoh), acs-eval.

Tiny runs only (a 50-step scenario, 4 worlds, small batches): they check the plumbing, not
the learning. Every wait has a deadline; none synchronises with a sleep.
"""

from __future__ import annotations

import hashlib
import json
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from support import train_command

from agents.learn.checkpoint import load_checkpoint
from launch.procs import start, wait_for_line
from sim_server.config import SCENARIO_DIR

pytestmark = pytest.mark.e2e  # every test here starts real processes


@pytest.fixture
def scenario(tmp_path: Path) -> Path:
    """The wargame with 50-step episodes."""
    text = (SCENARIO_DIR / "wargame.toml").read_text()
    path = tmp_path / "tiny.toml"
    path.write_text(text.replace("max_steps = 1000", "max_steps = 50"))
    return path


def _versions(agent_log: Path) -> list[int]:
    return [int(v) for v in re.findall(r"weights version (\d+) in use", agent_log.read_text())]


def _updates_in_checkpoint_line(line: str) -> int:
    """Updates of an ``acs-train: checkpoint PATH after N updates`` line, else -1."""
    found = re.match(r"acs-train: checkpoint .* after (\d+) updates", line)
    return int(found.group(1)) if found else -1


def test_mardpg_trains_and_eval_reads_the_checkpoint(scenario: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    done = subprocess.run(train_command("--algo", "mardpg", "--scenario", str(scenario),
                                 "--minutes", "2", "--updates", "150", "--out", str(out)),
                          capture_output=True, text=True, timeout=150)
    assert done.returncode == 0, done.stderr + done.stdout
    ckpt = load_checkpoint(out / "policy.pt")
    assert ckpt.hparams.algo == "mardpg" and ckpt.hparams.batch_size == 64
    assert ckpt.learner.updates >= 150 and ckpt.meta["scenario_source"] == str(scenario)
    assert json.loads((out / "hparams.json").read_text())["warmup_steps"] == 100
    assert (out / "command.txt").read_text().startswith("acs-train ")
    versions = _versions(out / "agent.log")
    assert versions[0] == 0 and versions[-1] > 10 and versions == sorted(versions)

    report = tmp_path / "eval.json"
    done = subprocess.run([sys.executable, "-m", "apps.eval", str(out / "policy.pt"),
                           "--episodes", "4", "--worlds", "4", "--out", str(report)],
                          capture_output=True, text=True, timeout=90)
    assert done.returncode == 0, done.stderr + done.stdout
    assert "| run | episodes |" in done.stdout
    data = json.loads(report.read_text())
    assert data["episodes"] >= 4 and data["steps_per_episode"] == 50
    for key in ("arrivals_per_episode", "detections_per_episode", "success_rate"):
        assert key in data
    flown = data["policy"]
    assert flown["checkpoint"] == str(out / "policy.pt") and flown["learner"] == "mardpg"
    assert flown["sha256"] == hashlib.sha256((out / "policy.pt").read_bytes()).hexdigest()
    assert flown["flight"]["rules"] == [] and flown["flight"]["homing_m"] == 0.0


def test_sigint_keeps_a_checkpoint_and_resume_continues(scenario: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    proc = start(train_command("--algo", "maddpg", "--scenario", str(scenario),
                                          "--minutes", "5", "--checkpoint-every", "1",
                                          "--out", str(out)),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        wait_for_line(proc, lambda line: _updates_in_checkpoint_line(line) > 0, timeout_s=60)
        proc.send_signal(signal.SIGINT)
        output, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, output
    first = load_checkpoint(out / "policy.pt")
    assert first.learner.updates > 0

    resumed = tmp_path / "resumed"
    done = subprocess.run(train_command("--algo", "maddpg", "--scenario", str(scenario),
                                 "--minutes", "2", "--updates", "30", "--out", str(resumed),
                                 "--resume", str(out / "policy.pt")),
                          capture_output=True, text=True, timeout=150)
    assert done.returncode == 0, done.stderr + done.stdout
    second = load_checkpoint(resumed / "policy.pt")
    assert second.learner.updates >= first.learner.updates + 30
    assert second.meta["ticks"] > first.meta["ticks"]
    assert second.meta["weights_version"] > first.meta["weights_version"]
