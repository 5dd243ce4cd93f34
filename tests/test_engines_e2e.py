"""Agents, trainer, evaluator and visualiser run unchanged against the non-built-in engines.

Each engine is served by a real ``acs-server --engine NAME`` process; nothing here knows
which engine it talks to beyond the command line.
"""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
from support import DEADLINE_S, Proc, train_command, viz_args

from acs_bridge.client import Client
from agents.learn.checkpoint import load_checkpoint, meta_from_info, save_checkpoint
from agents.learn.hparams import Hyperparameters
from agents.learn.registry import make_learner
from agents.viz import paths
from agents.viz.readback import read_recording
from sim_server.config import SCENARIO_DIR
from sim_server.engines import make_engine

pytestmark = pytest.mark.e2e  # every test here starts real processes


@dataclass(frozen=True)
class Case:
    """An engine and a short-episode scenario of it."""

    engine: str
    steps: int

    def scenario(self, tmp_path: Path) -> str:
        """A scenario of this engine whose episodes last ``steps`` steps."""
        if self.engine == "mpe":
            return f"simple_spread:max_cycles={self.steps}"
        path = tmp_path / "short.toml"
        text = (SCENARIO_DIR / "wargame.toml").read_text()
        path.write_text(text.replace("max_steps = 1000", f"max_steps = {self.steps}"))
        return str(path)


CASES = [Case("mpe", 25), Case("jsbsim", 40)]


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.engine)
def test_acs_train_and_acs_eval_run_on_it_unchanged(case: Case, tmp_path: Path) -> None:
    out, scenario = tmp_path / "run", case.scenario(tmp_path)
    done = subprocess.run(train_command("--engine", case.engine, "--scenario", scenario,
                                        "--worlds", "4", "--algo", "maddpg", "--minutes", "2",
                                        "--updates", "20", "--out", str(out)),
                          capture_output=True, text=True, timeout=150)
    assert done.returncode == 0, done.stderr + done.stdout
    ckpt = load_checkpoint(out / "policy.pt")
    assert ckpt.meta["engine"] == case.engine and ckpt.learner.updates >= 20
    report = tmp_path / "eval.json"
    done = subprocess.run([sys.executable, "-m", "apps.eval", str(out / "policy.pt"),
                           "--episodes", "4", "--worlds", "2", "--out", str(report)],
                          capture_output=True, text=True, timeout=90)
    assert done.returncode == 0, done.stderr + done.stdout
    data = json.loads(report.read_text())
    assert data["episodes"] >= 4 and data["steps_per_episode"] <= case.steps


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.engine)
def test_a_server_an_agent_and_acs_viz_run_on_it_unchanged(
        case: Case, start_server, endpoint: str, tmp_path: Path, procs: list[Proc]) -> None:
    sim, save, scenario = f"{case.engine}viz", tmp_path / "run.rrd", case.scenario(tmp_path)
    info = make_engine(case.engine, scenario, 3, 1).info
    hp = Hyperparameters(algo="maddpg", hidden=16)
    checkpoint = save_checkpoint(tmp_path / "fresh" / "policy.pt",
                                 make_learner(hp, info.n_agents, info.obs_size), hp,
                                 meta_from_info(info))
    start_server(endpoint, "--engine", case.engine, "--scenario", scenario, "--agents", "3",
                 "--command-timeout", "30", sim=sim)
    with Client(sim=sim, connect=endpoint, agent="observer") as observer:
        assert observer.info.engine == info
    procs.append(viz := Proc(*viz_args(sim, endpoint, save, "--episodes", "1")))
    viz.wait_line("acs-viz: following")
    procs.append(agent := Proc("-m", "apps.agent", str(checkpoint), "--sim", sim,
                               "--connect", endpoint, "--max-ticks", str(case.steps + 5),
                               "--log-level", "WARNING"))
    assert agent.popen.wait(timeout=DEADLINE_S) == 0, agent.seen
    assert viz.popen.wait(timeout=DEADLINE_S) == 0, viz.seen
    recording = read_recording(save)
    for name in [paths.uav(i) for i in range(3)] + [paths.target(j) for j in range(3)]:
        assert f"/{name}" in recording.entities, name
    ticks = recording.entities[f"/{paths.uav(0)}"].at("Points3D:positions")
    assert max(ticks) >= case.steps, "the visualiser stopped before the episode ended"
    verify = subprocess.run([sys.executable, "-m", "apps.replay", str(save), "--verify"],
                            capture_output=True, text=True, timeout=DEADLINE_S)
    assert verify.returncode == 0, verify.stderr
