"""Exit codes tell the truth: every command exits non-zero, saying why, when its job failed.

Each case is the reported failure rerun as a user would (real processes, real Zenoh): a killed
trainer under ``acs-train``, a checkpoint with flipped bytes or NaN weights under ``acs-eval``
and ``acs-demo``, an agent whose every command is refused, an evaluator that saw too few
episodes, and ``acs-server --idle-timeout``. Every wait has a deadline; none is a sleep.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from faults import SHIPPED, copy_checkpoint, flip_weight_bytes, nan_checkpoint, wait_descendants
from support import train_command

from acs_bridge.client import Client
from acs_bridge.session import free_loopback_endpoint
from launch.procs import module, start, stop_all, wait_for_line
from sim_server.config import SCENARIO_DIR

pytestmark = pytest.mark.e2e  # every test here starts real processes

SIM = "exits"

REFUSING_SERVER = """
import sys
from acs_bridge import stepper
from acs_bridge.schema import ProtocolError
def refuse(self, command, tick, stale_ticks=0):
    raise ProtocolError("bad_value", "refused by the fault injector")
stepper.CommandBook.validate = refuse
from apps.server import main
sys.exit(main(sys.argv[1:]))
"""
"""``acs-server`` whose command book refuses every command (a real server, one fault)."""


@pytest.fixture
def tiny(tmp_path: Path) -> Path:
    """The wargame with 20-step episodes."""
    path = tmp_path / "tiny.toml"
    path.write_text((SCENARIO_DIR / "wargame.toml").read_text()
                    .replace("max_steps = 1000", "max_steps = 20"))
    return path


def _run(argv: list[str], timeout_s: float = 60) -> tuple[subprocess.CompletedProcess, float]:
    started = time.monotonic()
    done = subprocess.run(argv, capture_output=True, text=True, timeout=timeout_s)
    return done, time.monotonic() - started


def _server(endpoint: str, *args: str, argv: list[str] | None = None) -> subprocess.Popen:
    """A server (``argv``: another entry point taking acs-server's flags), once it answers."""
    proc = start([*(argv or module("apps.server")), "--listen", endpoint, "--sim", SIM, *args],
                 stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    with Client(sim=SIM, connect=endpoint, agent="probe", timeout_s=30, commands=False):
        pass
    return proc


def _fly(endpoint: str, ticks: int) -> None:
    """Step the server ``ticks`` times from this process: full speed, due east."""
    with Client(sim=SIM, connect=endpoint, agent="pilot") as client:
        info = client.info.engine
        velocity = np.full((info.n_worlds, info.n_agents), info.v_max)
        direction = np.zeros((info.n_worlds, info.n_agents, 3))
        direction[..., 0] = 1.0
        client.fetch_latest()
        for _ in range(ticks):
            client.step(velocity, direction)


def test_acs_train_names_the_trainer_and_fails_when_it_is_killed(tiny: Path,
                                                                 tmp_path: Path) -> None:
    proc = start(train_command("--algo", "maddpg", "--scenario", str(tiny), "--minutes", "2",
                               "--checkpoint-every", "600", "--out", str(tmp_path / "run")),
                 stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        kids = wait_descendants(proc.pid, ["apps.trainer", "apps.agent"], 60)
        trainer = next(pid for pid, cmd in kids.items() if "apps.trainer" in cmd)
        os.kill(trainer, signal.SIGKILL)
        output, _ = proc.communicate(timeout=60)
    finally:
        stop_all([proc])
    assert proc.returncode == 1, output
    assert "the trainer was killed by SIGKILL" in output and "finished" not in output, output


def test_acs_eval_refuses_a_checkpoint_with_flipped_bytes_in_seconds(tmp_path: Path) -> None:
    path = copy_checkpoint(SHIPPED, tmp_path / "run" / "policy.pt")
    flip_weight_bytes(path)
    done, took = _run(module("apps.eval", str(path), "--episodes", "2"))
    assert done.returncode == 2, done.stdout + done.stderr
    assert "corrupt or was modified: its SHA-256" in done.stderr
    assert not (tmp_path / "run" / "eval.json").exists()
    assert took < 20, f"acs-eval took {took:.1f}s to refuse the checkpoint"
    print(f"acs-eval refused a flipped checkpoint in {took:.1f}s", file=sys.stderr)


def test_acs_eval_stops_everything_when_the_agent_fails_on_a_nan_policy(tmp_path: Path) -> None:
    path = nan_checkpoint(SHIPPED, tmp_path / "nan" / "policy.pt")
    report = tmp_path / "eval.json"
    done, took = _run(module("apps.eval", str(path), "--episodes", "2", "--worlds", "1",
                             "--out", str(report)))
    assert done.returncode == 1, done.stdout + done.stderr
    assert "policy produced a non-finite speed" in done.stderr         # the agent's error
    assert "the agent exited with status 1 before the evaluator was done" in done.stderr
    assert not report.exists()
    assert took < 40, f"acs-eval took {took:.1f}s (the evaluator's idle timeout is 60 s)"
    print(f"acs-eval failed on a NaN policy in {took:.1f}s", file=sys.stderr)


def test_acs_demo_fails_naming_the_child_that_died(tmp_path: Path) -> None:
    path = copy_checkpoint(SHIPPED, tmp_path / "run" / "policy.pt")
    flip_weight_bytes(path)
    done, took = _run(module("apps.demo", "--policy", str(path), "--episodes", "1",
                             "--no-record", "--out", str(tmp_path / "out")))
    assert done.returncode == 1, done.stdout + done.stderr
    assert "the agent exited with status 2 before the evaluator was done" in done.stderr
    assert "SHA-256" in done.stderr
    print(f"acs-demo failed on a flipped checkpoint in {took:.1f}s", file=sys.stderr)


def test_an_agent_whose_every_command_is_refused_exits_1() -> None:
    endpoint = free_loopback_endpoint()
    server = _server(endpoint, argv=[sys.executable, "-c", REFUSING_SERVER])
    try:
        done, took = _run(module("apps.agent", "--sim", SIM, "--connect", endpoint,
                                 "--log-level", "WARNING"))
    finally:
        stop_all([server])
    assert done.returncode == 1, done.stderr
    assert "refused 10 commands in a row (0 accepted before)" in done.stderr
    assert "bad_value: refused by the fault injector" in done.stderr
    print(f"the agent gave up in {took:.1f}s", file=sys.stderr)


def test_the_evaluator_fails_without_episodes_and_marks_a_short_report(tiny: Path,
                                                                      tmp_path: Path) -> None:
    endpoint = free_loopback_endpoint()
    server = _server(endpoint, "--scenario", str(tiny), "--command-timeout", "30")
    common = ["--sim", SIM, "--connect", endpoint]
    try:
        none = tmp_path / "none.json"
        done, _ = _run(module("apps.evaluator", *common, "--episodes", "3",
                              "--idle-timeout", "1", "--out", str(none)))
        assert done.returncode == 1 and not none.exists(), done.stderr
        assert "no episode evaluated" in done.stderr
        short = tmp_path / "short.json"
        evaluator = start(module("apps.evaluator", *common, "--episodes", "50",
                                 "--idle-timeout", "2", "--out", str(short)),
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        wait_for_line(evaluator, "evaluator: listening", timeout_s=30)
        _fly(endpoint, ticks=70)   # 3 episodes of 20 steps, then silence
        out, err = evaluator.communicate(timeout=60)
    finally:
        stop_all([server])
    assert evaluator.returncode == 1, err
    report = json.loads(short.read_text())
    assert report["episodes"] >= 1 and report["complete"] is False
    assert report["stopped"] == "idle" and report["episodes_requested"] == 50
    assert report["incomplete_reason"] == (f"{report['episodes']} episodes of 50 requested "
                                           "finished; no frame for 2s")
    assert f"| wargame, 3 agents | {report['episodes']} |" in out
    assert "incomplete evaluation" in err


def test_the_server_exits_after_idle_exit_seconds_without_a_client() -> None:
    endpoint = free_loopback_endpoint()
    server = _server(endpoint, "--idle-timeout", "2")
    try:
        with Client(sim=SIM, connect=endpoint, agent="watcher", commands=False):
            with pytest.raises(subprocess.TimeoutExpired):   # a subscriber keeps it alive
                server.wait(timeout=3)
            left = time.monotonic()
        code = server.wait(timeout=20)
        idle = time.monotonic() - left
        output = server.stdout.read()
    finally:
        stop_all([server])
    assert code == 0, output
    assert "no client seen for 2s (--idle-timeout); exiting" in output
    assert 1.5 < idle < 6, f"exited {idle:.1f}s after the last client left"
    print(f"the server exited {idle:.1f}s after its last client left", file=sys.stderr)
