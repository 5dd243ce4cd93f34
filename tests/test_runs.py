"""Server restarts, as an operator meets them: SIGKILL the server with an agent, an evaluator
and ``acs-viz`` attached, start it again on the same port, and every client goes on with the
new run (docs/reliability.md, "Server restart").

Each process logs with a timestamp; a client's ``new run`` line against the new server's
``serving`` line is how long it took to resume (the goal: under 2 s).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from datetime import datetime
from pathlib import Path

import numpy as np
import pytest
from support import DEADLINE_S, Proc, viz_args

from acs_bridge.client import Client, IncompatibleRunError, NewRunError
from acs_bridge.session import free_loopback_endpoint
from apps.viz import segment_path

pytestmark = pytest.mark.e2e

SIM = "runs"
RESUME_GOAL_S = 2.0


def stamp(line: str) -> datetime:
    """The time of a log line written with ``%(asctime)s`` first."""
    return datetime.strptime(" ".join(line.split()[:2]), "%Y-%m-%d %H:%M:%S,%f")


def server(endpoint: str, scenario: Path, *extra: str) -> tuple[Proc, str, datetime]:
    """A server process; its run id and when it was up (its ``serving`` line)."""
    proc = Proc("-m", "apps.server", "--listen", endpoint, "--sim", SIM, "--scenario",
                str(scenario), "--worlds", "2", "--log-level", "INFO", *extra)
    line = proc.wait_line("serving")
    return proc, line.split(" run ")[1].split()[0], stamp(line)


def short_scenario(tmp_path: Path, max_steps: int = 25, agents: int = 3) -> Path:
    path = tmp_path / f"short{agents}.toml"
    path.write_text(f'name = "short"\n[uav]\ncount = {agents}\n[episode]\n'
                    f'max_steps = {max_steps}\n')
    return path


def test_a_restart_on_the_same_port_is_followed_by_every_client(tmp_path: Path,
                                                                procs: list[Proc]) -> None:
    endpoint, scenario = free_loopback_endpoint(), short_scenario(tmp_path)
    report, save = tmp_path / "eval.json", tmp_path / "runs.rrd"
    first, run1, _ = server(endpoint, scenario)
    procs.append(first)
    procs.append(evaluator := Proc("-m", "apps.evaluator", "--sim", SIM, "--connect",
                                   endpoint, "--out", str(report)))
    procs.append(viz := Proc(*viz_args(SIM, endpoint, save)))
    viz.wait_line("acs-viz: following")
    procs.append(agent := Proc("-m", "apps.agent", "--sim", SIM, "--connect", endpoint))
    evaluator.wait_line("episode 2 ")
    with Client(sim=SIM, connect=endpoint, agent="probe", commands=False, observer=True,
                join="latest") as probe:  # kill it in the middle of an episode
        while (frame := probe.next_frame()) is not None and frame.state.episode_step.min() < 5:
            pass
    assert frame is not None

    os.kill(first.popen.pid, signal.SIGKILL)
    first.popen.wait(timeout=DEADLINE_S)
    procs.append(second := server(endpoint, scenario)[0])
    run2, up = second.seen[-1].split(" run ")[1].split()[0], stamp(second.seen[-1])
    assert run2 != run1
    resumed = {name: (stamp(proc.wait_line(f"new run {run2}")) - up).total_seconds()
               for name, proc in (("agent", agent), ("evaluator", evaluator), ("viz", viz))}
    assert max(resumed.values()) < RESUME_GOAL_S, resumed
    before = sum(1 for line in evaluator.seen if " episode " in line)
    evaluator.wait_line(lambda line: " episode " in line
                        and sum(" episode " in s for s in evaluator.seen) > before + 2)

    for proc in (evaluator, viz, agent):
        os.kill(proc.popen.pid, signal.SIGINT)
    assert [p.popen.wait(timeout=DEADLINE_S) for p in (evaluator, viz, agent)] == [0, 0, 0]
    data = json.loads(report.read_text())
    assert [r["run"] for r in data["runs"]] == [run1, run2]
    assert all(r["episodes"] > 0 for r in data["runs"])
    assert data["episodes"] == sum(r["episodes"] for r in data["runs"])
    cut = [i for i in data["interrupted"] if i["cause"] == "new_run"]
    assert cut and all(i["run"] == run1 for i in cut)  # the episodes the kill cut short
    for path in (save, segment_path(save, run2)):      # one recording per run
        verify = subprocess.run([sys.executable, "-m", "apps.replay", str(path),
                                 "--verify"], capture_output=True, text=True,
                                timeout=DEADLINE_S)
        assert verify.returncode == 0, verify.stderr
    print(f"resume after restart: {resumed}")


def test_a_waiting_step_raises_on_a_new_run_and_an_other_engine_is_refused(
        tmp_path: Path, procs: list[Proc]) -> None:
    endpoint = free_loopback_endpoint()
    scenario = short_scenario(tmp_path)
    procs.append(first := server(endpoint, scenario, "--command-timeout", "30")[0])
    with Client(sim=SIM, connect=endpoint, agent="stepper", timeout_s=10.0) as client:
        frame = client.reset(seed=1)
        velocity = np.full((2, 3), 20.0)
        direction = np.tile([1.0, 0.0, 0.0], (2, 3, 1))
        frame = client.step(velocity, direction)
        first.kill()
        procs.append(second := server(endpoint, scenario, "--command-timeout", "30")[0])
        with pytest.raises(NewRunError):
            client.step(velocity, direction)
        frame = client.next_frame(timeout_s=5.0)  # the new run's current frame comes first
        assert frame is not None and frame.run == client.run and frame.tick == 0
        assert client.runs == [client.runs[0], frame.run]
        assert client.step(velocity, direction).tick == 1
        second.kill()
        procs.append(server(endpoint, short_scenario(tmp_path, agents=4))[0])
        with pytest.raises(IncompatibleRunError, match="agents"):
            while client.next_frame(timeout_s=0.5) is not None or True:
                pass
