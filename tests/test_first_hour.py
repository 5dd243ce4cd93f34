"""A new user's first hour, as they meet it: the defaults of the commands work together.

Real processes over real Zenoh, run from an empty folder as a user runs them: ``acs-train``
writes where ``acs-eval``, compose and the docs look and says what to run next; ``acs-eval``
flies a scripted policy by name, shows progress and writes under ``runs/``; ``acs-demo``
names the policy that flew and keeps each policy's results apart; a speed-range refusal and
a busy port say how to get on; ``acs-up`` listens on loopback; a headless ``acs-replay``
says there is no display; ``acs-viz`` parts each verify. Every wait has a deadline.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from faults import SHIPPED
from support import DEADLINE_S, train_command

from apps.replay import rerun_command
from launch.procs import Child, module
from launch.stack import AGENT, VISUALISER, ServerSpec, Stack
from sim_server.config import SCENARIO_DIR

pytestmark = pytest.mark.e2e  # every test here starts real processes

BIN = Path(sys.executable).parent


def _run(argv: list[str], cwd: Path, timeout_s: float = 180,
         env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(argv, cwd=cwd, capture_output=True, text=True, timeout=timeout_s,
                          env=env)


def _short(tmp_path: Path, *replace: tuple[str, str]) -> Path:
    """The wargame with 50-step episodes (and ``replace`` applied to its TOML)."""
    text = (SCENARIO_DIR / "wargame.toml").read_text().replace("max_steps = 1000",
                                                               "max_steps = 50")
    for old, new in replace:
        text = text.replace(old, new)
    path = tmp_path / "short.toml"
    path.write_text(text)
    return path


def test_acs_train_writes_runs_train_and_says_what_to_run_next(tmp_path: Path) -> None:
    done = _run(train_command("--scenario", str(_short(tmp_path)), "--minutes", "2",
                              "--updates", "30"), cwd=tmp_path)
    assert done.returncode == 0, done.stderr + done.stdout
    assert (tmp_path / "runs" / "train" / "policy.pt").is_file()
    assert "acs-train: checkpoint runs/train/policy.pt" in done.stdout
    assert "next: acs-eval runs/train/policy.pt" in done.stdout
    assert "acs-train: finished: " in done.stdout and '{"event"' not in done.stdout
    assert "%|" not in done.stderr   # no progress bar where stderr is not a terminal


def test_acs_eval_flies_a_scripted_policy_shows_progress_and_writes_under_runs(
        tmp_path: Path) -> None:
    done = _run([str(BIN / "acs-eval"), "greedy", "--episodes", "3", "--worlds", "1",
                 "--scenario", str(_short(tmp_path)), "--progress-every", "0.5"], cwd=tmp_path)
    assert done.returncode == 0, done.stderr + done.stdout
    report = json.loads((tmp_path / "runs" / "eval-greedy.json").read_text())
    assert report["episodes"] == 3 and report["policy"] == {"scripted": "greedy"}
    assert "| greedy | 3 |" in done.stdout
    assert "acs-evaluator: " in done.stderr and " of 3 episodes" in done.stderr


def test_a_speed_range_refusal_names_clamp_speed(tmp_path: Path) -> None:
    faster = _short(tmp_path, ("v_max = 35.0", "v_max = 40.0"))
    done = _run([str(BIN / "acs-eval"), str(SHIPPED), "--episodes", "1", "--worlds", "1",
                 "--scenario", str(faster), "--out", str(tmp_path / "eval.json")],
                cwd=tmp_path)
    assert done.returncode == 1, done.stderr
    assert "speed range differs" in done.stderr and "--clamp-speed" in done.stderr


def test_acs_demo_names_the_policy_and_keeps_each_policy_apart(tmp_path: Path) -> None:
    done = _run([str(BIN / "acs-demo"), "--policy", "greedy", "--episodes", "1",
                 "--scenario", str(_short(tmp_path)), "--no-record"], cwd=tmp_path)
    assert done.returncode == 0, done.stderr + done.stdout
    assert "acs-demo: flying the scripted greedy policy on short, 3 agents" in done.stdout
    assert "| greedy on short, 3 agents | 1 |" in done.stdout
    report = json.loads((tmp_path / "runs" / "demo-greedy" / "demo-eval.json").read_text())
    assert report["policy"] == {"scripted": "greedy"}
    assert not (tmp_path / "runs" / "demo-eval.json").exists()   # the shipped policy's


def test_a_busy_port_says_how_to_pick_another(start_server, endpoint: str,
                                              tmp_path: Path) -> None:
    start_server(endpoint)
    done = _run(module("apps.server", "--listen", endpoint, "--sim", "second"), cwd=tmp_path,
                timeout_s=DEADLINE_S)
    assert done.returncode == 2
    port = endpoint.rsplit(":", 1)[1]
    assert f"port {port} is in use by another process" in done.stderr
    assert "--listen tcp/127.0.0.1:PORT" in done.stderr and "ACS_ZENOH_LISTEN" in done.stderr


def _listening(port: int) -> set[str]:
    """Local addresses (hex, as /proc/net/tcp writes them) listening on ``port``."""
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            address, _, hexport = local.rpartition(":")
            if state == "0A" and int(hexport, 16) == port:
                found.add(address)
    return found


def test_acs_up_listens_on_loopback_only(endpoint: str) -> None:
    port = int(endpoint.rsplit(":", 1)[1])
    up = Child([str(BIN / "acs-up"), "--port", f"7447={port}"], stream="stdout",
               cwd=Path(__file__).resolve().parents[1])
    try:
        up.wait_line("server is healthy", timeout_s=120)
        addresses = _listening(port)
    finally:
        up.stop()
    assert addresses == {"0100007F"}, addresses   # 127.0.0.1, not 0.0.0.0 (00000000)


def test_headless_replay_says_there_is_no_display(tmp_path: Path) -> None:
    recording = tmp_path / "rec.rrd"
    with Stack("headless") as stack:
        stack.start_server(ServerSpec(str(_short(tmp_path)), 3, 1, 0))
        viz = stack.start_client("viz", VISUALISER, "--out", str(recording), "--nice", "0",
                                 "--episodes", "1", ready=True)
        stack.start_client("agent", AGENT, "--log-level", "WARNING")
        assert viz.wait(timeout=DEADLINE_S) == 0
    env = {k: v for k, v in os.environ.items()   # analytics off: conftest
           if k not in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET")}
    done = _run([str(BIN / "acs-replay"), str(recording)], cwd=tmp_path, timeout_s=DEADLINE_S,
                env=env)
    assert done.returncode == 2, done.stderr
    assert "no display here" in done.stderr and "--summary" in done.stderr
    assert "--web" in done.stderr and "EventLoopError" not in done.stderr


def test_a_long_recording_is_cut_into_parts_that_each_verify(tmp_path: Path) -> None:
    recording = tmp_path / "rec.rrd"
    with Stack("parts") as stack:
        stack.start_server(ServerSpec(str(_short(tmp_path)), 3, 1, 0))
        viz = stack.start_client("viz", VISUALISER, "--out", str(recording), "--nice", "0",
                                 "--part-frames", "40", "--batch-window", "0.01",
                                 "--episodes", "3", ready=True)
        stack.start_client("agent", AGENT, "--log-level", "WARNING")
        assert viz.wait(timeout=DEADLINE_S) == 0
    parts = sorted(tmp_path.glob("rec*.rrd"))
    assert len(parts) >= 2 and recording.with_name("rec.2.rrd") in parts, parts
    for part in parts:   # Rerun's own check, footers included
        done = _run(rerun_command("rrd", "verify", str(part)), cwd=tmp_path)
        assert done.returncode == 0, (part, done.stderr)
    summary = _run([str(BIN / "acs-replay"), str(recording), "--summary"], cwd=tmp_path)
    assert summary.returncode == 0 and summary.stdout.count("== ") == len(parts)
