"""No orphans, no lost files: SIGKILL of a launcher leaves no child running.

Each launcher (``acs-train``, ``acs-eval``, ``acs-demo``, ``acs-up``) is started for real,
awaited until all its children run (their pids read from ``/proc``, with a deadline), killed
with SIGKILL, and every descendant must then be gone within :data:`GONE_S` (the children get
SIGTERM from the kernel: :func:`launch.procs.start`). What they write survives: the trainer,
whose stdout pipe broke with its launcher, still writes its final checkpoint without a
traceback; the visualiser still closes and publishes its recording.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from faults import ROOT, SHIPPED, wait_descendants, wait_gone
from support import train_command

from acs_bridge.session import free_loopback_endpoint
from agents.learn.checkpoint import load_checkpoint
from launch.procs import module, start, stop_all
from sim_server.config import SCENARIO_DIR

pytestmark = pytest.mark.e2e  # every test here starts real processes

GONE_S = 45.0
"""Deadline for every child of a killed launcher to exit (the trainer saves first). An orphan
runs forever; a child stopping cleanly usually takes 1-5 s here, but in CI an evaluator still
connecting (up to 10 s to reach the router, 10 s for ``info``) once took over 20 s."""
BIN = Path(sys.executable).parent


@dataclass
class Launch:
    """How to start one launcher in ``tmp`` and what to expect of it."""

    argv: Callable[[Path], list[str]]
    """Its command line, given the test's folder."""
    children: list[str]
    """A piece of each child's command line; all must be running before the kill."""
    check: Callable[[Path], None] = field(default=lambda tmp: None)
    """What must hold in ``tmp`` once every child is gone."""
    cwd: Callable[[Path], Path] | None = None
    """Folder to run it in (default: the repository)."""


def _train(tmp: Path) -> list[str]:
    scenario = tmp / "tiny.toml"
    scenario.write_text((SCENARIO_DIR / "wargame.toml").read_text()
                        .replace("max_steps = 1000", "max_steps = 50"))
    return train_command("--algo", "maddpg", "--scenario", str(scenario), "--minutes", "5",
                         "--checkpoint-every", "600", "--out", str(tmp / "run"))


def _trainer_finished_cleanly(tmp: Path) -> None:
    """Its only checkpoint is the final one (checkpoints every 600 s), written after its
    stdout broke; no traceback in its log."""
    assert load_checkpoint(tmp / "run" / "policy.pt").meta["ticks"] >= 0
    log = (tmp / "run" / "trainer.log").read_text()
    assert "Traceback" not in log and "BrokenPipe" not in log, log[-3000:]


def _recording_published(tmp: Path) -> None:
    assert (tmp / "out" / "demo.rrd").stat().st_size > 0
    assert not (tmp / "out" / "demo.rrd.partial").exists()


def _compose_project(tmp: Path) -> Path:
    for name in ("compose.yaml", ".env"):
        shutil.copy(ROOT / name, tmp / name)
    return tmp


LAUNCHERS = {
    "acs-train": Launch(_train, ["apps.server", "apps.trainer", "apps.agent"],
                        _trainer_finished_cleanly),
    "acs-eval": Launch(lambda tmp: module("apps.eval", str(SHIPPED), "--episodes", "1000",
                                          "--out", str(tmp / "eval.json")),
                       ["apps.server", "apps.evaluator", "apps.agent"]),
    "acs-demo": Launch(lambda tmp: module("apps.demo", "--episodes", "1000", "--out",
                                          str(tmp / "out")),
                       ["apps.server", "apps.evaluator", "apps.viz",
                        "apps.agent"], _recording_published),
    "acs-up": Launch(lambda tmp: [str(BIN / "acs-up"), "--port",
                                  f"7447={free_loopback_endpoint().rsplit(':', 1)[1]}"],
                     ["acs-server", "acs-evaluator", "acs-viz", "acs-agent"],
                     cwd=_compose_project),
}


@pytest.mark.parametrize("name", sorted(LAUNCHERS))
def test_sigkill_of_a_launcher_leaves_no_child_running(name: str, tmp_path: Path) -> None:
    launch = LAUNCHERS[name]
    cwd = launch.cwd(tmp_path) if launch.cwd else ROOT
    env = {k: v for k, v in os.environ.items() if k != "COMPOSE_PROFILES"}
    with (tmp_path / "launcher.log").open("w") as output:
        proc = start(launch.argv(tmp_path), cwd=cwd, env=env, stdout=output,
                     stderr=subprocess.STDOUT)
    children: dict[int, str] = {}
    left: list[int] = []
    try:
        children = wait_descendants(proc.pid, launch.children, timeout_s=90)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
        killed = time.monotonic()
        left = wait_gone(list(children), GONE_S)
        took = time.monotonic() - killed
    finally:
        stop_all([proc])
        for pid in left:   # never leave the orphans this test found behind
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
    assert not left, f"still running {GONE_S:g}s after SIGKILL of {name}: " \
                     f"{[children[pid] for pid in left]}"
    launch.check(tmp_path)
    print(f"{name}: {len(children)} children gone {took:.1f}s after SIGKILL", file=sys.stderr)
