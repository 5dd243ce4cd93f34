"""The learner registry: names, clear errors for unknown ones, and a third learner in one line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from acs_bridge.engine import EngineInfo, ObservationField, StepResult
from acs_bridge.messages import Frame, weights_from_bytes, weights_to_bytes
from agents.learn.checkpoint import load_checkpoint, meta_from_info, save_checkpoint
from agents.learn.experience import ExperienceBuilder
from agents.learn.hparams import Hyperparameters
from agents.learn.overrides import resolve
from agents.learn.registry import (
    LEARNERS,
    UnknownLearnerError,
    learner_names,
    make_learner,
)
from agents.pilots.learned import LearnedPolicy, weights_config
from apps import train, trainer

K, N, D = 3, 2, 4
INFO = EngineInfo(engine="test", scenario="unit", agents=("a", "b"), n_worlds=K, n_radars=0,
                  n_targets=1, dt=1.0, max_steps=50, origin=(0.0, 0.0, 0.0),
                  observation=(ObservationField("x", D, "", ""),), v_min=10.0, v_max=30.0)


def _frames(ticks: int, seed: int = 0) -> list[Frame]:
    """Frames whose applied command depends on the previous observation (so it can be learnt)."""
    rng = np.random.default_rng(seed)
    obs, frames = rng.normal(size=(K, N, D)).astype(np.float32), []
    for tick in range(ticks):
        velocity = 20.0 + 10.0 * np.tanh(obs[..., 0])
        direction = np.stack([np.cos(obs[..., 1]), np.sin(obs[..., 1]), np.zeros((K, N))], -1)
        obs = rng.normal(size=(K, N, D)).astype(np.float32)
        state = StepResult(obs=obs, reward=np.zeros((K, N), np.float32),
                           terminated=np.zeros(K, bool), truncated=np.zeros(K, bool),
                           episode=np.zeros(K, np.int32), episode_step=np.full(K, tick, np.int32),
                           reset=np.full(K, tick == 0), uav={}, radar={}, target={}, events=[])
        frames.append(Frame(sim="t", tick=tick, time_s=float(tick), state=state,
                            applied_velocity=velocity.astype(np.float32),
                            applied_direction=direction.astype(np.float32),
                            applied_source=np.zeros((K, N), np.uint8)))
    return frames


def test_the_registry_lists_both_learners() -> None:
    assert learner_names() == ["maddpg", "mardpg"]
    for name in learner_names():
        learner = make_learner(Hyperparameters(algo=name, hidden=8, lstm_hidden=4), N, D)
        assert learner.algo == name and (learner.n_agents, learner.obs_size) == (N, D)


def test_unknown_algo_gives_a_clear_error(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(UnknownLearnerError, match="unknown algo 'dqn'; known: maddpg, mardpg"):
        Hyperparameters(algo="dqn")
    with pytest.raises(ValueError, match="known: maddpg, mardpg"):
        resolve("dqn", {})
    for parser in (train.build_parser(), trainer.build_parser()):
        assert "{maddpg,mardpg}" in parser.format_help()
        with pytest.raises(SystemExit):
            parser.parse_args(["--algo", "dqn"])
        err = capsys.readouterr().err
        assert "invalid choice: 'dqn'" in err and "maddpg" in err and "mardpg" in err


def test_make_learner_refuses_a_name_no_longer_registered(
        monkeypatch: pytest.MonkeyPatch) -> None:
    hp = Hyperparameters(algo="mardpg", hidden=8, lstm_hidden=4)
    monkeypatch.delitem(LEARNERS, "mardpg")
    with pytest.raises(UnknownLearnerError, match="unknown algo 'mardpg'; known: maddpg"):
        make_learner(hp, N, D)


def test_a_third_learner_is_one_module_and_one_registry_line(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setitem(LEARNERS, "toy", "toy_learner")    # tests/toy_learner.py
    assert "toy" in trainer.build_parser().format_help()
    assert train.build_parser().parse_args(["--algo", "toy"]).algo == "toy"
    hp = resolve("toy", {"batch_size": 64, "buffer_size": 600, "lr_actor": 0.05,
                         "seed": 2}).hparams
    learner = make_learner(hp, N, D)
    builder = ExperienceBuilder(learner, INFO)             # its own replay, via make_replay
    for frame in _frames(120):
        builder.add(frame)
    assert builder.transitions == 119 * K and len(builder.replay) == 119 * K
    rng = np.random.default_rng(0)
    losses = [learner.update(builder.replay.sample(learner.samples_per_update, rng))["loss"]
              for _ in range(150)]
    assert np.mean(losses[-10:]) < 0.5 * np.mean(losses[:5]) and learner.updates == 150

    path = save_checkpoint(tmp_path / "toy.pt", learner, hp, meta_from_info(INFO))
    loaded = load_checkpoint(path)
    assert loaded.learner.algo == "toy" and loaded.learner.updates == 150
    frame = _frames(3, seed=9)[-1]
    expected, _ = learner.act(frame.state.obs, learner.initial_state(K))
    policy = LearnedPolicy.from_checkpoint(path, INFO)
    np.testing.assert_array_equal(policy.actions(frame), expected)
    payload = weights_to_bytes("t", 1, "toy", learner.actor_arrays(), 0.0,
                               weights_config(learner))
    remote = LearnedPolicy.from_weights(weights_from_bytes(payload), INFO)
    np.testing.assert_allclose(remote.actions(frame), expected, atol=1e-6)
