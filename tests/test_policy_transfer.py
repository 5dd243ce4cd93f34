"""A policy trained on one speed range flown on an engine with another (acs-agent --clamp-speed)."""

from pathlib import Path

import numpy as np
import pytest

from acs_bridge.local import LocalBackend
from agents.learn.checkpoint import CheckpointError, meta_from_info, save_checkpoint
from agents.learn.hparams import Hyperparameters
from agents.learn.registry import make_learner
from agents.pilots.learned import LearnedPolicy
from sim_server.engines import make_engine


def test_speeds_keep_their_trained_meaning_and_are_clipped(tmp_path: Path) -> None:
    builtin = make_engine("acs-like", "wargame", 3, 1).info
    jsbsim = make_engine("jsbsim", "wargame", 3, 1)
    assert (jsbsim.info.v_min, jsbsim.info.v_max) != (builtin.v_min, builtin.v_max)
    hp = Hyperparameters(algo="maddpg")
    path = save_checkpoint(tmp_path / "p.pt", make_learner(hp, 3, builtin.obs_size), hp,
                           meta_from_info(builtin))
    with pytest.raises(CheckpointError, match="speed range differs"):
        LearnedPolicy.from_checkpoint(path, jsbsim.info)
    policy = LearnedPolicy.from_checkpoint(path, jsbsim.info, clamp_speed=True)
    assert (policy.v_min, policy.v_max) == (builtin.v_min, builtin.v_max)
    with LocalBackend(jsbsim) as backend:
        frame = backend.reset(seed=3)
        actions = policy.actions(frame)
        speed, _ = policy.act_frame(frame)
    trained = builtin.v_min + (np.clip(actions[..., 0], -1, 1) + 1) / 2 * (
        builtin.v_max - builtin.v_min)
    np.testing.assert_allclose(speed, np.clip(trained, jsbsim.info.v_min, jsbsim.info.v_max),
                               rtol=1e-6)
