"""One live writer per output: a second run that would write the same recording, report or
run folder exits 2 naming the holder, before it touches the file; a killed holder blocks
nothing; a child writes under its parent's claim."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from support import DEADLINE_S, Proc, viz_args

from launch.output_claim import (
    CLAIMS_VARIABLE,
    OutputInUseError,
    claim_output,
    claim_outputs,
    lock_path,
)

HOLD = ("import sys; from launch.output_claim import claim_output; "
        "claim = claim_output(sys.argv[1]); print('held', flush=True); sys.stdin.read()")
"""A process that claims argv[1] and holds it until its stdin closes."""


def holder(path: Path, env: dict[str, str] | None = None) -> subprocess.Popen:
    """A live process holding ``path`` (it has said so when this returns)."""
    proc = subprocess.Popen([sys.executable, "-c", HOLD, str(path)], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    assert proc.stdout is not None and proc.stdout.readline() == "held\n", proc.stderr
    return proc


def test_a_live_holder_refuses_a_second_claim_and_a_killed_one_blocks_nothing(
        tmp_path: Path) -> None:
    report = tmp_path / "eval.json"
    proc = holder(report)
    try:
        with pytest.raises(OutputInUseError, match=f"pid {proc.pid} on") as refused:
            claim_output(report)
        assert str(report) in str(refused.value) and "--out" in str(refused.value)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=DEADLINE_S)
    with claim_output(report):          # the kernel dropped the dead holder's lock
        assert lock_path(report).exists()
    assert not lock_path(report).exists() and not report.exists()


def test_all_or_none_and_a_child_writes_under_its_parents_claim(tmp_path: Path) -> None:
    free, held = tmp_path / "free.rrd", tmp_path / "held.rrd"
    proc = holder(held)
    try:
        with pytest.raises(OutputInUseError):
            claim_outputs(free, held)
        with claim_output(free):        # the failed pair gave `free` back
            child = holder(free)        # inherits this process's claim in its environment
            child.communicate(timeout=DEADLINE_S)
            assert child.returncode == 0
        assert str(free) not in os.environ.get(CLAIMS_VARIABLE, "")
    finally:
        proc.communicate(timeout=DEADLINE_S)


def test_a_second_recorder_of_the_same_file_exits_2_and_the_first_file_verifies(
        endpoint: str, start_server, procs, tmp_path: Path) -> None:
    sim, save = "claim", tmp_path / "runs" / "shared.rrd"
    start_server(endpoint, "--scenario", "wargame", "--agents", "3", sim=sim)
    procs.append(first := Proc(*viz_args(sim, endpoint, save)))
    first.wait_line("acs-viz: following")
    second = subprocess.run([sys.executable, *viz_args(sim, endpoint, save)],
                            capture_output=True, text=True, timeout=DEADLINE_S)
    assert second.returncode == 2
    assert f"{save} is being written by another live run (pid {first.popen.pid}" \
        in second.stderr
    evaluator = subprocess.run(
        [sys.executable, "-m", "apps.evaluator", "--sim", sim, "--connect", endpoint,
         "--episodes", "1", "--out", str(save)], capture_output=True, text=True,
        timeout=DEADLINE_S)
    assert evaluator.returncode == 2 and "another live run" in evaluator.stderr
    procs.append(agent := Proc("-m", "apps.agent", "--sim", sim, "--connect", endpoint,
                               "--max-ticks", "20", "--log-level", "WARNING"))
    assert agent.popen.wait(timeout=DEADLINE_S) == 0
    first.stop()
    assert first.popen.returncode == 0, first.seen
    verify = subprocess.run([sys.executable, "-m", "apps.replay", str(save), "--verify"],
                            capture_output=True, text=True, timeout=DEADLINE_S)
    assert verify.returncode == 0, verify.stdout + verify.stderr
