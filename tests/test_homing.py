"""Terminal homing: a UAV near an unfound target flies straight at it; the rest fly the policy."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from acs_bridge.local import LocalBackend
from acs_bridge.messages import Frame
from agents.learn.checkpoint import load_checkpoint, save_checkpoint
from agents.learn.flight import FlightOptions
from agents.pilots.homing import TerminalHoming, nearest_unfound
from agents.pilots.learned import LearnedPolicy
from agents.pilots.options import with_options
from agents.pilots.shield import RadarShield
from sim_server.config import load_scenario
from sim_server.engine import AcsEngine
from study.in_process import summary_in_process

SHIPPED_3 = "policies/wargame3-maddpg/policy.pt"


class Eastward:
    """Every UAV flies east at 20 m/s."""

    def __init__(self) -> None:
        self.forgotten = 0

    def act_frame(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        k, n = np.shape(frame.state.uav["enu"])[:2]
        direction = np.zeros((k, n, 3))
        direction[..., 0] = 1.0
        return np.full((k, n), 20.0), direction

    def forget(self) -> None:
        self.forgotten += 1


def test_the_nearest_unfound_target_is_chosen_and_found_ones_are_skipped() -> None:
    pos = np.array([[[0.0, 0.0]]])
    targets = np.array([[[100.0, 0.0], [0.0, 300.0]]])
    offset, dist = nearest_unfound(pos, targets, np.array([[False, True]]))
    assert np.allclose(offset, [[[0.0, 300.0]]]) and np.allclose(dist, [[300.0]])
    offset, dist = nearest_unfound(pos, targets, np.array([[False, False]]))
    assert np.isinf(dist).all() and not offset.any()
    offset, dist = nearest_unfound(pos, np.zeros((1, 0, 2)), np.zeros((1, 0), bool))
    assert np.isinf(dist).all() and offset.shape == (1, 1, 2)


def test_uavs_within_the_radius_head_for_their_target_and_the_rest_keep_the_command() -> None:
    backend = LocalBackend(AcsEngine(load_scenario("wargame", agents=3), n_worlds=4))
    frame = backend.reset(seed=7)
    state = frame.state
    offset, dist = nearest_unfound(np.asarray(state.uav["enu"][..., :2], float),
                                   np.asarray(state.target["enu"][..., :2], float),
                                   ~np.asarray(state.target["found"], bool))
    radius = float(np.median(dist))
    homing = TerminalHoming(Eastward(), radius)
    speed, direction = homing.act_frame(frame)
    near = dist < radius
    assert near.any() and (~near).any()
    assert np.allclose(direction[near][:, :2], offset[near] / dist[near][:, None])
    assert np.allclose(direction[near][:, 2], 0.0)
    assert np.array_equal(direction[~near], np.tile([1.0, 0.0, 0.0], ((~near).sum(), 1)))
    assert np.array_equal(speed, np.full(dist.shape, 20.0))
    assert homing.homed == near.sum() and homing.flown == near.size
    assert homing.share == pytest.approx(near.mean())
    homing.forget()
    assert homing.policy.forgotten == 1
    with pytest.raises(ValueError, match="homing radius"):
        TerminalHoming(Eastward(), 0.0)


def test_the_agent_flies_homing_inside_the_shield(tmp_path: Path) -> None:
    ckpt = load_checkpoint(SHIPPED_3)
    out = save_checkpoint(tmp_path / "homed.pt", ckpt.learner, ckpt.hparams, ckpt.meta,
                          FlightOptions(shield_margin_m=250.0, homing_m=1000.0))
    assert load_checkpoint(out).flight.homing_m == 1000.0
    backend = LocalBackend(AcsEngine(load_scenario("wargame", agents=3), n_worlds=2))
    info = backend.info.engine
    flying = with_options(LearnedPolicy.from_checkpoint(out, info), info, train=False)
    assert isinstance(flying, RadarShield) and isinstance(flying.policy, TerminalHoming)
    assert flying.policy.radius_m == 1000.0
    alone = with_options(LearnedPolicy.from_checkpoint(out, info), info, train=False,
                         flight=FlightOptions())
    assert isinstance(alone, LearnedPolicy)   # asked to fly the actor alone: no rule around it


def test_homing_ends_the_orbits_of_the_shielded_shipped_policy() -> None:
    backend = LocalBackend(AcsEngine(load_scenario("wargame", agents=3), n_worlds=16))
    info = backend.info.engine
    policy = LearnedPolicy.from_checkpoint(SHIPPED_3, info)
    reports = []
    for inner in (policy, TerminalHoming(policy, 1000.0)):
        flying = RadarShield(policy=inner, margin_m=250.0, v_min=info.v_min)
        reports.append(summary_in_process(backend, flying, 32, seed=12345))
    print("steps and arrivals, shielded then shielded + homing:",
          [(r["steps_per_episode"], r["arrivals_per_episode"]) for r in reports])
    assert reports[1]["steps_per_episode"] < reports[0]["steps_per_episode"]
    assert reports[1]["arrivals_per_episode"] > reports[0]["arrivals_per_episode"]
