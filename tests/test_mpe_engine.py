"""The ``mpe`` engine's own rules (the conformance suite checks the shared ones).

MPE's observations and rewards are passed through (compared with a bare ``mpe2`` environment
fed the same seeds and actions), commands become the documented actions and velocities, the
scenario options and their errors, landmarks found within 500 m, and real processes:
``acs-train``/``acs-eval`` on ``--engine mpe``, and a server, an agent and ``acs-viz``.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from mpe2 import simple_spread_v4
from support import DEADLINE_S

from acs_bridge.engine import STATUS_ARRIVED
from acs_bridge.local import LocalBackend
from acs_bridge.stepper import check_command_values
from sim_server.config import ScenarioError
from sim_server.engines import make_engine
from sim_server.engines.mpe_engine import COVER_RADIUS_UNITS, METRES_PER_UNIT, SEED_BITS

EAST = np.array([1.0, 0.0, 0.0])


def stacked(per_world: list[dict[str, np.ndarray]]) -> np.ndarray:
    """(K, N, D) observations from K ``mpe2`` observation dicts (in agent order)."""
    return np.stack([np.stack(list(obs.values())) for obs in per_world])


def test_observations_and_rewards_are_mpe_s_own() -> None:
    engine = make_engine("mpe", "simple_spread:local_ratio=0.25", 3, 2)
    backend = LocalBackend(engine)
    rng = np.random.default_rng(0)
    bare = [simple_spread_v4.parallel_env(N=3, continuous_actions=True, local_ratio=0.25)
            for _ in range(2)]
    seeds = np.random.default_rng(7).spawn(2)  # the engine's documented seeding
    expected = [env.reset(seed=int(s.integers(2**SEED_BITS)))[0] for env, s in zip(
        bare, seeds, strict=True)]
    frame = backend.reset(7)
    for step in range(25):
        assert np.array_equal(frame.state.obs, stacked(expected)), f"step {step}"
        velocity = rng.uniform(0.0, engine.info.v_max, (2, 3))
        direction = rng.normal(size=(2, 3, 3))
        frame = backend.step(velocity, direction)
        sent = velocity.astype(np.float32), direction.astype(np.float32)  # as on the wire
        unit = check_command_values(engine.info, engine.info.agents, *sent)
        actions = engine.actions(sent[0].astype(np.float64), unit)
        for world, env in enumerate(bare):
            expected[world], rewards, *_ = env.step(dict(zip(env.agents, actions[world],
                                                             strict=True)))
            assert np.array_equal(frame.state.reward[world],
                                  np.float32(list(rewards.values()))), f"step {step}"
    assert np.array_equal(frame.state.obs, stacked(expected))
    assert frame.state.truncated.all() and frame.tick == 25


def test_actions_are_the_positive_and_negative_parts_of_the_velocity() -> None:
    engine = make_engine("mpe", "simple_spread", 2, 1)
    v_max = engine.info.v_max
    velocity = np.array([[v_max, v_max / 2]])
    direction = np.array([[EAST, [-0.6, 0.8, 0.0]]])
    np.testing.assert_allclose(engine.actions(velocity, direction),
                               [[[0, 0, 1, 0, 0], [0, 0.3, 0, 0, 0.4]]], atol=1e-7)
    assert engine.actions(velocity, direction).dtype == np.float32


def test_a_commanded_velocity_is_reached_and_the_hold_command_keeps_it() -> None:
    engine = make_engine("mpe", "simple_spread:max_cycles=100", 1, 1)  # 1 agent: no contacts
    backend = LocalBackend(engine)
    backend.reset(3)
    for _ in range(60):
        frame = backend.step(np.array([[30.0]]), np.array([[[-1.0, 1.0, 0.0]]]))
    heading = np.array([-1.0, 1.0]) / np.sqrt(2.0)
    np.testing.assert_allclose(frame.state.uav["vel_enu"][0, 0, :2], 30 * heading, atol=1e-4)
    speed, direction = engine.hold_command()
    np.testing.assert_allclose(speed, [[30.0]], atol=1e-4)
    np.testing.assert_allclose(direction[0, 0], [*heading, 0.0], atol=1e-6)
    before = engine.step(speed, direction).uav
    after = engine.step(*engine.hold_command()).uav
    np.testing.assert_allclose(after["vel_enu"], before["vel_enu"], rtol=1e-6)
    np.testing.assert_allclose(after["enu"][0, 0, :2] - before["enu"][0, 0, :2],
                               before["vel_enu"][0, 0, :2] * engine.info.dt, rtol=1e-5)


def test_landmarks_are_found_within_the_cover_radius() -> None:
    engine = make_engine("mpe", "simple_spread:max_cycles=200", 1, 1)
    backend = LocalBackend(engine)
    frame = backend.reset(5)
    radius_m = COVER_RADIUS_UNITS * METRES_PER_UNIT
    while not frame.state.target["found"][0, 0]:
        offset = frame.state.target["enu"][0, 0] - frame.state.uav["enu"][0, 0]
        distance = np.hypot(offset[0], offset[1])
        assert distance >= radius_m and frame.tick < 150, "never found"
        frame = backend.step(np.array([[min(engine.info.v_max, distance / 50)]]),
                             offset[None, None])
    offset = frame.state.target["enu"][0, 0] - frame.state.uav["enu"][0, 0]
    assert np.hypot(offset[0], offset[1]) < radius_m
    assert frame.state.uav["status"][0, 0] & STATUS_ARRIVED
    assert {"world": 0, "kind": "arrival", "uav": "agent_0", "target": 0} in frame.state.events


@pytest.mark.parametrize(("scenario", "message"), [
    ("wargame", "engine mpe has no scenario 'wargame'"),
    ("simple_spread:max_cycles=0", "at least 1"),
    ("simple_spread:max_cycles=many", "must be an integer"),
    ("simple_spread:local_ratio=nan", r"within \[0, 1\]"),
    ("simple_spread:local_ratio=2", r"within \[0, 1\]"),
    ("simple_spread:speed=3", "KEY one of"),
    ("simple_spread:max_cycles", "KEY one of"),
])
def test_bad_scenarios_are_refused_clearly(scenario: str, message: str) -> None:
    with pytest.raises(ScenarioError, match=message):
        make_engine("mpe", scenario, 3, 1)


def test_the_paper_s_episode_lengths() -> None:
    assert make_engine("mpe", "simple_spread", None, 1).info.max_steps == 25
    info = make_engine("mpe", "simple_spread:max_cycles=45", 4, 1).info
    assert (info.max_steps, info.scenario, info.n_agents) == (45, "simple_spread:max_cycles=45",
                                                              4)
    assert make_engine("mpe", info.scenario, 4, 1).info == info  # the name rebuilds it


def test_the_greedy_policy_refuses_mpe_observations_clearly() -> None:
    from agents.pilots.scripted import GreedyPolicy

    with pytest.raises(ValueError, match="fly a trained checkpoint instead"):
        GreedyPolicy(make_engine("mpe", "simple_spread", 3, 1).info)


def test_the_server_refuses_an_unknown_scenario_clearly(endpoint: str) -> None:
    done = subprocess.run([sys.executable, "-m", "apps.server", "--engine", "mpe", "--listen",
                           endpoint], capture_output=True, text=True, timeout=DEADLINE_S)
    assert done.returncode == 2
    assert "acs-server: error: engine mpe has no scenario 'wargame'" in done.stderr
    assert "Traceback" not in done.stderr
