"""Peers: an actor of another library flies our evaluation; TorchRL trains on our env.

The exported-actor tests need torch only; the TorchRL tests skip without TorchRL (the
``peers`` extra).
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from torch import nn

from acs_bridge.engine import EngineInfo
from agents.learn.checkpoint import meta_from_info
from agents.pilots.external import (
    ACTION_FIELDS,
    ExternalActorError,
    ExternalPolicy,
    load_actor,
    quiet_jit,
    save_actor,
)
from launch.procs import wait_for_line
from sim_server.env import make_env
from study.peers import torchrl_train

BIN = Path(sys.executable).parent


class TinyActor(nn.Module):
    """A fixed random map of observations to actions, big enough to leave the action box,
    with no horizontal direction for the first UAV (the env keeps its heading)."""

    def __init__(self, n_agents: int, obs_size: int) -> None:
        super().__init__()
        torch.manual_seed(3)
        self.lin = nn.Linear(obs_size, len(ACTION_FIELDS))
        mask = torch.ones(n_agents, len(ACTION_FIELDS))
        mask[0, 1:3] = 0.0
        self.register_buffer("mask", mask)
        self.register_buffer("offset", torch.tensor([20.0, 0.0, 0.0, 0.0]))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return (self.lin(obs) * 30.0 + self.offset) * self.mask


def write_actor(path: Path, info: EngineInfo, **changes: object) -> Path:
    with quiet_jit():
        traced = torch.jit.trace(TinyActor(info.n_agents, info.obs_size),
                                 torch.zeros(info.n_agents, info.obs_size))
    meta = {**meta_from_info(info), "algo": "tiny", "library": "tests",
            "action_fields": list(ACTION_FIELDS), **changes}
    path.write_bytes(save_actor(traced, meta))
    return path


@pytest.fixture(scope="module")
def info() -> EngineInfo:
    env = make_env("wargame", 3)
    yield env.backend.info.engine
    env.close()


def test_a_matching_actor_flies_every_world_and_a_mismatch_is_refused(tmp_path: Path,
                                                                     info: EngineInfo) -> None:
    policy = ExternalPolicy.from_file(write_actor(tmp_path / "ok.ts", info), info)
    assert policy.algo == "tests tiny"
    env = make_env("wargame", 3)
    env.reset(seed=5)
    state = env.frame.state   # one world, seen as four
    four = replace(env.frame, state=replace(
        state, obs=np.repeat(state.obs, 4, axis=0),
        uav={k: np.repeat(v, 4, axis=0) for k, v in state.uav.items()}))
    speed, direction = policy.act_frame(four)
    assert speed.shape == (4, 3) and direction.shape == (4, 3, 3)
    assert (speed >= info.v_min).all() and (speed <= info.v_max).all()
    assert np.abs(direction).max() <= 1.0
    env.close()

    wrong = write_actor(tmp_path / "four.ts", info, agents=["a", "b", "c", "d"])
    with pytest.raises(ExternalActorError, match=r"four.ts does not fit this engine: trained "
                       r"for 4 agents, engine has 3"):
        ExternalPolicy.from_file(wrong, info)
    layout = write_actor(tmp_path / "layout.ts", info, observation=[{"name": "x", "size": 25}])
    with pytest.raises(ExternalActorError, match="observation layout differs"):
        ExternalPolicy.from_file(layout, info)
    actions = write_actor(tmp_path / "actions.ts", info, action_fields=["a", "b", "c"])
    with pytest.raises(ExternalActorError, match="actions are"):
        ExternalPolicy.from_file(actions, info)
    bare = tmp_path / "bare.ts"
    with quiet_jit():
        torch.jit.save(torch.jit.trace(nn.Linear(2, 2), torch.zeros(1, 2)), str(bare))
    with pytest.raises(ExternalActorError, match="no exported actor"):
        load_actor(bare)
    junk = tmp_path / "junk.ts"
    junk.write_bytes(b"not a zip")
    with pytest.raises(ExternalActorError, match="cannot load exported actor"):
        load_actor(junk)


def test_the_frame_path_sends_what_the_env_sends_for_the_same_observations(
        tmp_path: Path, info: EngineInfo) -> None:
    path = write_actor(tmp_path / "actor.ts", info)
    actor, _ = load_actor(path)
    policy = ExternalPolicy.from_file(path, info)
    env = make_env("wargame", 3)
    sent = []
    backend_step = env.backend.step
    env.backend.step = lambda v, d, uavs=None: (sent.append((v.copy(), d.copy())),
                                                backend_step(v, d, uavs))[1]
    obs, _ = env.reset(seed=7)
    for _ in range(40):
        frame = env.frame
        stacked = np.stack([obs[a] for a in env.possible_agents])
        np.testing.assert_array_equal(stacked, frame.state.obs[0])
        with torch.no_grad():
            actions = actor(torch.from_numpy(stacked)).numpy()
        speed, direction = policy.act_frame(frame)
        obs, *_ = env.step(dict(zip(env.possible_agents, actions, strict=True)))
        np.testing.assert_allclose(speed[0], sent[-1][0][0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(direction[0], sent[-1][1][0], rtol=0, atol=1e-12)
        if not env.agents:
            obs, _ = env.reset()
    assert max(float(v[0].max()) for v, _ in sent) == info.v_max   # clipped as the env clips
    env.close()


def test_bad_flags_and_a_missing_torchrl_exit_2(monkeypatch: pytest.MonkeyPatch,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        torchrl_train.main(["--algo", "mappo", "--minutes", "0"])
    assert exc.value.code == 2
    with pytest.raises(SystemExit) as exc:
        torchrl_train.main(["--algo", "ppo"])
    assert exc.value.code == 2
    monkeypatch.setattr(torchrl_train, "library_versions", lambda: None)
    assert torchrl_train.main(["--algo", "maddpg"]) == 2
    assert "pip install torchrl==0.15.0" in capsys.readouterr().err


@pytest.mark.parametrize("algo", ["mappo", "maddpg"])
def test_the_exported_actor_is_torchrls_deterministic_policy(algo: str) -> None:
    pytest.importorskip("torchrl")
    from torchrl.envs import RewardSum, TransformedEnv
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    from study.peers.env import WithoutInfos
    from study.peers.recipes import RECIPES

    torch.manual_seed(0)
    base = PettingZooWrapper(env=WithoutInfos(make_env("wargame", 3)), seed=1)
    env = TransformedEnv(base, RewardSum(in_keys=base.reward_keys, reset_keys=["_reset"]))
    recipe = RECIPES[algo](env)
    obs = env.rollout(50, break_when_any_done=False).get(recipe.obs_key)
    traced = recipe.exported(obs)   # raises if it differs from TorchRL's policy
    with torch.no_grad():
        ours = traced(obs)
    torch.testing.assert_close(ours, recipe.deterministic_actions(obs), rtol=0, atol=1e-5)
    assert ours.shape == (50, 3, 4)
    if algo == "maddpg":   # TorchRL 0.15's TanhDelta shifts the speed's parameter by 23.5
        assert float(ours[..., 0].min()) > 34.9   # so an untrained actor flies at v_max
    env.close()


def train_command(out: Path, algo: str, *extra: str) -> list[str]:
    return [sys.executable, "-m", "study.peers.torchrl_train", "--algo", algo, "--seed", "2",
            "--out", str(out), "--progress-every", "0", *extra]


def check_outputs(out: Path, info: EngineInfo, algo: str, batch: int, stopped: str) -> None:
    rows = [json.loads(line) for line in (out / "progress.jsonl").read_text().splitlines()]
    assert {r["event"] for r in rows[:-1]} == {"progress"} and rows[-1]["event"] == "done"
    assert rows[-1]["stopped"] == stopped and rows[-1]["failure"] is None
    assert rows[-1]["frames"] >= batch and rows[-1]["updates"] > 0
    settings = json.loads((out / "settings.json").read_text())
    assert settings["settings"]["frames_per_batch"] == batch
    _, meta = load_actor(out / "actor.ts")
    assert (meta["algo"], meta["library"], meta["versions"]["torchrl"]) == (
        algo, "torchrl", "0.15.0")
    assert meta["training"]["stopped"] == stopped and meta["agents"] == list(info.agents)
    policy = ExternalPolicy.from_file(out / "actor.ts", info)
    actions = policy.actions(np.zeros((2, info.n_agents, info.obs_size), np.float32))
    assert actions.shape == (2, 3, 4)
    assert (actions[..., 0] >= info.v_min).all() and (actions[..., 0] <= info.v_max).all()


@pytest.mark.e2e
def test_a_short_mappo_run_writes_a_loadable_actor(tmp_path: Path, info: EngineInfo) -> None:
    pytest.importorskip("torchrl")
    result = subprocess.run(train_command(tmp_path, "mappo", "--iterations", "2",
                                          "--frames-per-batch", "400"),
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    assert "torchrl mappo: " in result.stdout and "2 iterations" in result.stdout
    check_outputs(tmp_path, info, "mappo", 400, "budget")


@pytest.mark.e2e
def test_sigterm_stops_a_maddpg_run_at_once_and_it_writes_its_actor(
        tmp_path: Path, info: EngineInfo) -> None:
    pytest.importorskip("torchrl")
    proc = subprocess.Popen(train_command(tmp_path, "maddpg", "--minutes", "5",
                                          "--frames-per-batch", "200"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:   # a progress line per iteration: signal once the second is done
        seen = wait_for_line(proc, lambda line: ", 2 iterations," in line, timeout_s=90)
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=30)
        stdout = seen + stdout
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, stdout[-2000:] + stderr[-2000:]
    assert "stopped by signal SIGTERM" in stdout
    check_outputs(tmp_path, info, "maddpg", 200, "signal SIGTERM")


class Unwinding:
    """A recipe whose collection fails as TorchRL did when SIGTERM landed mid-update (a
    ``tensordict`` context manager raising ``RuntimeError`` on the way out), after
    ``signalled`` (None: no signal came)."""

    updates = 0

    def __init__(self, signalled: str | None) -> None:
        self.collector, self.signalled = self, signalled

    def __iter__(self):
        torchrl_train.INTERRUPTS.received = self.signalled
        raise RuntimeError("Converting a tensordict to boolean value is not permitted.")
        yield  # a generator, as a collector is

    def shutdown(self) -> None:
        raise RuntimeError("shut down while unwinding")


@pytest.mark.parametrize("signalled", ["SIGTERM", None])
def test_an_error_raised_while_unwinding_from_a_signal_is_the_signal_not_a_failure(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, signalled: str | None) -> None:
    monkeypatch.setattr(torchrl_train.INTERRUPTS, "received", None)
    run = torchrl_train.Run(torchrl_train.Budget(60.0))
    run.budget.start()
    with (tmp_path / "progress.jsonl").open("w") as progress:
        if signalled is None:    # no signal: a failed training, and shutdown's error is said
            with pytest.raises(RuntimeError, match="shut down"):
                torchrl_train.learn_until_done(run, Unwinding(None), torchrl_train.Returns("u"),
                                               progress, 30.0, "maddpg")
            assert run.failure is not None and "tensordict" in run.failure
            return
        torchrl_train.learn_until_done(run, Unwinding(signalled), torchrl_train.Returns("u"),
                                       progress, 30.0, "maddpg")
    assert run.stopped == "signal SIGTERM" and run.failure is None


@pytest.mark.e2e
def test_acs_demo_evaluates_an_exported_actor_and_refuses_one_that_does_not_fit(
        tmp_path: Path, info: EngineInfo) -> None:
    actor = write_actor(tmp_path / "actor.ts", info)
    demo = [str(BIN / "acs-demo"), "--policy", str(actor), "--episodes", "2", "--worlds", "2",
            "--no-record", "--seed", "12345"]
    result = subprocess.run([*demo, "--out", str(tmp_path / "ok")], capture_output=True,
                            text=True, timeout=180)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    report = json.loads((tmp_path / "ok" / "demo-eval.json").read_text())
    assert report["episodes"] == 2 and "| actor on wargame, 3 agents | 2 |" in result.stdout

    wrong = write_actor(tmp_path / "wrong.ts", info, v_min=1.0)
    demo[2] = str(wrong)
    result = subprocess.run([*demo, "--out", str(tmp_path / "wrong")], capture_output=True,
                            text=True, timeout=180)
    assert result.returncode == 1
    assert "the agent exited with status 2" in result.stderr
    assert "exported actor" in result.stderr and "speed range differs" in result.stderr
