"""The ego view: features in the UAV's heading frame, directions turned back to east/north,
and learners, checkpoints and weights messages that carry the layout it needs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from acs_bridge.local import LocalBackend
from acs_bridge.messages import Weights
from agents.learn.checkpoint import load_checkpoint, meta_from_info, save_checkpoint
from agents.learn.features import EgoView
from agents.learn.hparams import Hyperparameters
from agents.learn.registry import make_learner
from agents.pilots.learned import LearnedPolicy, weights_config
from sim_server.config import load_scenario
from sim_server.engine import AcsEngine


def info(algo_agents: int = 3):
    return AcsEngine(load_scenario("wargame", agents=algo_agents), n_worlds=2).info


def test_bearings_are_read_in_the_heading_frame_and_turned_back() -> None:
    layout = info().observation
    view = EgoView(layout)
    obs = torch.zeros(1, view.obs_size)
    obs[0, 1] = 1.0                      # flying due north
    target = 16                          # target_rel's first pair: 16, 17 (after 2+2+4+8)
    obs[0, target], obs[0, target + 1] = 2.0, 0.0      # 2 km due east: on the right
    f = view.features(obs)
    n_pairs = len(view.xs)
    forward, left = f[0, 1 + len(view.keep):][:n_pairs], f[0, 1 + len(view.keep) + n_pairs:]
    k = view.xs.tolist().index(target)
    assert forward[k] == pytest.approx(0.0, abs=1e-6) and left[k] == pytest.approx(-1.0, abs=1e-4)
    # "straight on" in the UAV's frame flies north; "left" flies west
    pre = torch.tensor([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    world = view.to_world(pre, obs.expand(2, -1))
    assert torch.allclose(world[:, 1:], torch.tensor([[0.0, 1.0], [-1.0, 0.0]]), atol=1e-6)


def test_the_view_refuses_a_layout_without_a_velocity() -> None:
    from acs_bridge.engine import ObservationField
    with pytest.raises(ValueError, match="self_vel"):
        EgoView([ObservationField("target_rel", 2, "km", "")])


@pytest.mark.parametrize("algo", ["maddpg", "mardpg"])
def test_ego_learners_act_update_save_and_travel_as_weights(algo: str, tmp_path: Path) -> None:
    engine_info = info()
    hp = Hyperparameters(algo=algo, hidden=8, lstm_hidden=8, batch_size=8, seq_len=2,
                         burn_in=1, buffer_size=256, actor_features="ego")
    with pytest.raises(ValueError, match="observation layout"):
        make_learner(hp, engine_info.n_agents, engine_info.obs_size)
    learner = make_learner(hp, engine_info.n_agents, engine_info.obs_size,
                           observation=engine_info.observation)
    with LocalBackend(AcsEngine(load_scenario("wargame", agents=3), n_worlds=2)) as b:
        frame = b.reset(seed=1)
        state = learner.initial_state(2)
        acts, state = learner.act(np.array(frame.state.obs), state)
        assert acts.shape == (2, 3, 3) and np.all(np.abs(acts) <= 1)
    path = save_checkpoint(tmp_path / "p.pt", learner, hp, meta_from_info(engine_info))
    again = load_checkpoint(path).learner
    obs = np.array(frame.state.obs)
    np.testing.assert_allclose(again.act(obs, again.initial_state(2))[0],
                               learner.act(obs, learner.initial_state(2))[0], atol=1e-6)
    message = Weights(sim="t", algo=algo, version=1, arrays=learner.actor_arrays(),
                      config=weights_config(learner), noise_std=0.0, pace_ticks=0)
    policy = LearnedPolicy.from_weights(message, engine_info)
    assert policy.learner.view is not None
    np.testing.assert_allclose(policy.learner.act(obs, policy.learner.initial_state(2))[0],
                               learner.act(obs, learner.initial_state(2))[0], atol=1e-6)


def test_raw_is_the_default_and_left_out_of_the_dict() -> None:
    assert "actor_features" not in Hyperparameters().to_dict()
    with pytest.raises(ValueError, match="actor_features"):
        Hyperparameters(actor_features="polar")
