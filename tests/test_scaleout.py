"""Scale-out over loopback: a router, 3 servers joined to it, their 3 training agents and ONE
trainer learning from all of them, each a separate process. Waits on lines, with deadlines."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import pytest

from acs_bridge.client import Client
from acs_bridge.session import free_loopback_endpoint
from agents.learn.checkpoint import load_checkpoint
from agents.learn.hparams import Hyperparameters
from apps.router import READY_LINE as ROUTER_READY
from apps.trainer import READY_LINE as TRAINER_READY
from launch.procs import module, start, stop_all, wait_for_line

pytestmark = pytest.mark.e2e  # every test here starts real processes

SIMS = ("s0", "s1", "s2")


@pytest.fixture
def procs() -> Iterator[list[subprocess.Popen]]:
    """Processes to SIGTERM (then kill) at teardown, last started first."""
    started: list[subprocess.Popen] = []
    yield started
    stop_all(started)


def start_router(procs: list[subprocess.Popen], listen: str, *args: str) -> subprocess.Popen:
    """``acs-router`` on ``listen``, once it says it is ready."""
    proc = start(module("apps.router", "--listen", listen, *args),
                            stdout=subprocess.PIPE, text=True)
    procs.append(proc)
    wait_for_line(proc, ROUTER_READY, timeout_s=30)
    return proc


def start_servers(procs: list[subprocess.Popen], router: str, sims: tuple[str, ...],
                  *args: str) -> dict[str, str]:
    """One server per sim, each on its own port, joined to ``router``; waits until each
    answers ``info`` through the router; returns each sim's own endpoint."""
    own = {sim: free_loopback_endpoint() for sim in sims}
    for sim in sims:
        procs.append(start(module(
            "apps.server", "--listen", own[sim], "--connect", router, "--sim", sim,
            "--worlds", "2", "--command-timeout", "30", "--log-level", "WARNING", *args)))
    for sim in sims:
        with Client(sim=sim, connect=router, agent="probe", timeout_s=30):
            pass
    return own


def fed_by_every_sim(line: str) -> bool:
    """Whether a trainer progress line shows updates and transitions from every sim."""
    if not line.startswith("{"):
        return False
    progress = json.loads(line)
    sims = progress.get("sims", {})
    return progress.get("updates", 0) > 0 and all(
        sims.get(sim, {}).get("transitions", 0) > 0 for sim in SIMS)


def newest_version(agent_log: Path) -> int:
    """The newest weights version an agent's log says it uses (-1: none yet)."""
    text = agent_log.read_text() if agent_log.exists() else ""
    return max((int(v) for v in re.findall(r"weights version (\d+) in use", text)), default=-1)


def test_one_trainer_learns_from_three_servers_through_a_router(
        procs: list[subprocess.Popen], tmp_path: Path) -> None:
    router = free_loopback_endpoint()
    start_router(procs, router)
    own = start_servers(procs, router, SIMS)
    metrics_port = int(free_loopback_endpoint().rsplit(":", 1)[1])
    trainer = start(module(
        "apps.trainer", "--sim", ",".join(SIMS), "--connect", router, "--algo", "maddpg",
        "--metrics", str(metrics_port),
        "--set", "warmup_steps=60", "--set", "batch_size=32", "--set", "buffer_size=2000",
        "--publish-every", "5", "--progress-every", "0.5", "--minutes", "2", "--out",
        str(tmp_path / "run")), stdout=subprocess.PIPE, text=True)
    procs.append(trainer)
    wait_for_line(trainer, TRAINER_READY, timeout_s=60)
    logs = {sim: tmp_path / f"agent-{sim}.log" for sim in SIMS}
    for sim in SIMS:
        # the last agent sits next to its server (as on a separate host), the others use
        # the router: weights reach both through the router network
        connect = own[sim] if sim == SIMS[-1] else router
        with logs[sim].open("w") as log:
            procs.append(start(module(
                "apps.agent", "--sim", sim, "--connect", connect, "--agent", f"a{sim}",
                "--train", "--idle-timeout", "60"), stdout=log, stderr=subprocess.STDOUT))
    # the agents start one after another: stop the trainer once every sim has fed it and
    # every agent flies with published weights (a fixed --updates count could be reached
    # before the last agent starts, and an agent started last may not have had weights yet)
    wait_for_line(trainer, lambda line: fed_by_every_sim(line) and all(
        newest_version(log) > 0 for log in logs.values()), timeout_s=150)
    with urllib.request.urlopen(f"http://127.0.0.1:{metrics_port}/metrics", timeout=10) as got:
        scraped = dict(line.rsplit(" ", 1) for line in got.read().decode().splitlines()
                       if line and not line.startswith("#"))
    assert float(scraped["acs_trainer_updates_total"]) > 0, scraped
    assert float(scraped["acs_trainer_replay_size"]) > 0, scraped
    trainer.send_signal(signal.SIGTERM)
    output, _ = trainer.communicate(timeout=60)
    assert trainer.returncode == 0, output
    done = [json.loads(line) for line in output.splitlines() if line.startswith("{")][-1]
    assert done["event"] == "done" and done["updates"] > 0
    # every agent explores on its own clock: the schedule runs on ticks over the sims
    noise = Hyperparameters().exploration_std(done["ticks"] // len(SIMS))
    assert done["noise_std"] == round(noise, 4) and noise > Hyperparameters().exploration_std(
        done["ticks"])
    for sim in SIMS:
        assert done["sims"][sim]["transitions"] > 0, done["sims"]
    ckpt = load_checkpoint(tmp_path / "run" / "policy.pt")
    assert ckpt.meta["sims"] == list(SIMS)
    stop_all(procs)
    for sim in SIMS:
        assert newest_version(logs[sim]) > 0, (sim, logs[sim].read_text()[-2000:])


def test_trainer_refuses_a_sim_named_twice() -> None:
    done = subprocess.run(module("apps.trainer", "--sim", "a,a", "--connect",
                                 free_loopback_endpoint()), capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 2 and "twice" in done.stderr
