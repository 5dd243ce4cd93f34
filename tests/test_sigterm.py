"""Every long-running process exits on SIGTERM within 10 s, leaving what it writes intact.

Each case starts what the process needs (a server, an agent), waits for a line showing the
process is at work (with a deadline, never a sleep), SIGTERMs it and checks its exit code and
its file: checkpoint readable, evaluation JSON valid, recording verified by ``acs-replay``.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from acs_bridge.client import Client
from acs_bridge.session import free_loopback_endpoint
from agents.learn.checkpoint import load_checkpoint
from launch.procs import module, start, stop_all, wait_for_line
from sim_server.config import SCENARIO_DIR

pytestmark = pytest.mark.e2e  # every test here starts real processes

SIM = "term"


class Rig:
    """A server on a free endpoint plus helpers to start processes against it."""

    def __init__(self, tmp: Path) -> None:
        self.tmp, self.endpoint = tmp, free_loopback_endpoint()
        self.procs: list[subprocess.Popen] = []
        scenario = tmp / "tiny.toml"
        scenario.write_text((SCENARIO_DIR / "wargame.toml").read_text()
                            .replace("max_steps = 1000", "max_steps = 20"))
        self.scenario = scenario

    def start(self, name: str, *args: str, piped: bool = False) -> subprocess.Popen:
        """``python -m name args`` (output piped and merged if ``piped``)."""
        out = subprocess.PIPE if piped else subprocess.DEVNULL
        proc = start(module(name, *args), stdout=out, stderr=subprocess.STDOUT,
                                text=True)
        self.procs.append(proc)
        return proc

    def server(self, piped: bool = False) -> subprocess.Popen:
        """The server, once its ``info`` answers."""
        proc = self.start("apps.server", "--listen", self.endpoint, "--sim", SIM, "--scenario",
                          str(self.scenario), "--worlds", "2", "--command-timeout", "30",
                          piped=piped)
        with Client(sim=SIM, connect=self.endpoint, agent="probe", timeout_s=30):
            pass
        return proc

    def client_args(self) -> list[str]:
        """``--sim`` and ``--connect`` of every client process."""
        return ["--sim", SIM, "--connect", self.endpoint]


@pytest.fixture
def rig(tmp_path: Path) -> Iterator[Rig]:
    """A :class:`Rig`; every process it started is stopped at teardown."""
    r = Rig(tmp_path)
    yield r
    stop_all(r.procs)


def case_router(rig: Rig) -> tuple[subprocess.Popen, Callable[[], None]]:
    proc = rig.start("apps.router", "--listen", rig.endpoint, piped=True)
    wait_for_line(proc, "router: ready", timeout_s=60)
    return proc, lambda: None


def case_server(rig: Rig) -> tuple[subprocess.Popen, Callable[[], None]]:
    return rig.server(piped=True), lambda: None


def case_agent(rig: Rig) -> tuple[subprocess.Popen, Callable[[], None]]:
    rig.server()
    proc = rig.start("apps.agent", *rig.client_args(), piped=True)
    wait_for_line(proc, lambda line: "greedy policy" in line, timeout_s=60)
    return proc, lambda: None


def case_evaluator(rig: Rig) -> tuple[subprocess.Popen, Callable[[], None]]:
    rig.server()
    report = rig.tmp / "eval.json"
    proc = rig.start("apps.evaluator", *rig.client_args(), "--out", str(report), piped=True)
    wait_for_line(proc, "evaluator: listening", timeout_s=60)
    rig.start("apps.agent", *rig.client_args())
    wait_for_line(proc, lambda line: "acs.evaluator episode" in line, timeout_s=60)
    return proc, lambda: json.loads(report.read_text())["episodes"] >= 1 or pytest.fail()


def case_visualiser(rig: Rig) -> tuple[subprocess.Popen, Callable[[], None]]:
    rig.server()
    rig.start("apps.agent", *rig.client_args())
    recording = rig.tmp / "term.rrd"
    proc = rig.start("apps.viz", "--sim", SIM, "--connect", rig.endpoint, "--out",
                     str(recording), "--nice", "0", piped=True)
    wait_for_line(proc, lambda line: "acs-viz: following" in line, timeout_s=60)

    def check() -> None:
        verify = subprocess.run(module("apps.replay", str(recording), "--verify"),
                                capture_output=True, text=True, timeout=60)
        assert verify.returncode == 0, verify.stdout + verify.stderr

    return proc, check


def case_trainer(rig: Rig) -> tuple[subprocess.Popen, Callable[[], None]]:
    rig.server()
    out = rig.tmp / "run"
    proc = rig.start("apps.trainer", *rig.client_args(), "--algo", "maddpg", "--set",
                     "warmup_steps=40", "--set", "batch_size=16", "--set", "buffer_size=1000",
                     "--progress-every", "0.3", "--checkpoint-every", "600", "--out", str(out),
                     piped=True)
    wait_for_line(proc, "trainer: ready", timeout_s=60)
    rig.start("apps.agent", *rig.client_args(), "--train")
    wait_for_line(proc, lambda line: line.startswith("{") and json.loads(line)["updates"] > 0,
                  timeout_s=60)
    return proc, lambda: load_checkpoint(out / "policy.pt").learner.updates > 0 or pytest.fail()


CASES = {"router": case_router, "server": case_server, "agent": case_agent,
         "evaluator": case_evaluator, "visualiser": case_visualiser, "trainer": case_trainer}


@pytest.mark.parametrize("name", sorted(CASES))
def test_sigterm_stops_the_process_within_10s_and_its_file_is_intact(rig: Rig,
                                                                     name: str) -> None:
    proc, check = CASES[name](rig)
    started = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    output, _ = proc.communicate(timeout=10)
    took = time.monotonic() - started
    assert proc.returncode == 0, output[-2000:]
    assert took < 10, f"{name} took {took:.1f}s to stop"
    check()
    print(f"{name} stopped in {took:.2f}s", file=sys.stderr)
