"""The ``jsbsim`` engine: JSBSim's J3Cub under the autopilot, behind the built-in engine's code."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from acs_bridge.geodesy import lla_to_ecef
from bench.engine_track import fly, track_scenario
from sim_server.config import ScenarioError, load_scenario
from sim_server.engines import make_engine
from sim_server.engines.jsbsim_autopilot import FT
from sim_server.engines.jsbsim_engine import JsbsimEngine

ALTITUDE_TOLERANCE_M = 1.5
"""Largest deviation from the flight altitude allowed in level flight and turns, metres."""


def course_deg(engine: JsbsimEngine) -> float:
    """UAV 0's course in world 0, degrees counter-clockwise from east."""
    return float(np.degrees(engine.worlds.heading[0, 0]))


def turned(engine: JsbsimEngine, start_rad: float) -> float:
    """Degrees UAV 0 turned counter-clockwise since ``start_rad``, within (-180, 180]."""
    return (course_deg(engine) - np.degrees(start_rad) + 180.0) % 360.0 - 180.0


def test_builds_and_describes_itself() -> None:
    engine = make_engine("jsbsim", "wargame", 3, 2)
    info = engine.info
    assert (info.engine, info.n_agents, info.n_worlds) == ("jsbsim", 3, 2)
    assert info.details["aircraft"] == "J3Cub" and info.details["fdm_rate_hz"] == 60.0
    assert (info.v_min, info.v_max) == (22.0, 35.0)  # the J3Cub's floor, the scenario's cap
    frame = engine.reset(0)
    assert frame.obs.shape == (2, 3, info.obs_size) and frame.reset.all()
    np.testing.assert_allclose(frame.uav["enu"][..., 2], 1000.0, atol=1e-3)
    assert engine.hold_command()[0].min() >= info.v_min


def test_straight_and_level_holds_course_and_altitude() -> None:
    engine = JsbsimEngine(track_scenario())
    _, up = fly(engine, [(60, 25.0, 0.0)])
    assert np.abs(up - 1000.0).max() < ALTITUDE_TOLERANCE_M
    speed = engine.worlds.speed[0, 0]
    assert abs(speed - 25.0) < 0.5


def test_turns_toward_the_commanded_direction() -> None:
    engine = JsbsimEngine(track_scenario())
    engine.worlds.reset_all(0)  # what each fly() starts from
    start = float(engine.worlds.heading[0, 0])
    fly(engine, [(3, 25.0, 90.0)])
    assert 10.0 < turned(engine, start) < 90.0  # turning left, the short way
    _, up = fly(engine, [(33, 25.0, 90.0)])
    assert abs(turned(engine, start) - 90.0) < 2.0
    assert np.abs(up - 1000.0).max() < ALTITUDE_TOLERANCE_M


def test_changes_speed_toward_the_command() -> None:
    engine = JsbsimEngine(track_scenario())
    fly(engine, [(30, 33.0, 0.0)])
    assert abs(engine.worlds.speed[0, 0] - 33.0) < 1.0


def run(engine: JsbsimEngine, seed: int, steps: int) -> list[np.ndarray]:
    """Reset with ``seed``, then ``steps`` fixed random commands; every frame's UAV truth."""
    rng = np.random.default_rng(7)
    frames = [engine.reset(seed)]
    for _ in range(steps):
        k, n = engine.worlds.speed.shape
        frames.append(engine.step(rng.uniform(22.0, 35.0, (k, n)), rng.normal(size=(k, n, 3))))
    return [np.concatenate([f.uav["lla"].ravel(), f.obs.ravel(), f.reward.ravel()])
            for f in frames]


def test_same_seed_and_commands_give_the_same_trajectory() -> None:
    scenario = load_scenario("wargame", agents=2)
    used = JsbsimEngine(scenario, n_worlds=2)
    run(used, 5, 3)  # an engine that has flown before resets to the same state
    a, b = run(used, 1, 15), run(JsbsimEngine(scenario, n_worlds=2), 1, 15)
    assert all(x.tobytes() == y.tobytes() for x, y in zip(a, b, strict=True))


def test_positions_are_jsbsims_geodetic_state() -> None:
    engine = JsbsimEngine(load_scenario("wargame", agents=2), n_worlds=2)
    engine.reset(3)
    velocity, direction = engine.hold_command()
    for _ in range(5):
        frame = engine.step(velocity, direction)
    for world, pilots in enumerate(engine.movement.pilots):
        for i, pilot in enumerate(pilots):
            f = pilot.fdm
            expected = (f["position/lat-geod-deg"], f["position/long-gc-deg"],
                        f["position/geod-alt-ft"] * FT)
            assert tuple(frame.uav["lla"][world, i]) == expected
    np.testing.assert_allclose(frame.uav["ecef"], lla_to_ecef(frame.uav["lla"]), rtol=0,
                               atol=1e-3)
    np.testing.assert_array_equal(frame.uav["enu"][..., :2], engine.worlds.pos)


def test_auto_reset_restarts_the_fdms_at_the_new_layout(tmp_path: Path) -> None:
    path = tmp_path / "short.toml"
    path.write_text('name = "short"\n[uav]\ncount = 2\n[episode]\nmax_steps = 2\n')
    engine = make_engine("jsbsim", str(path), None, 1)
    engine.reset(0)
    velocity, direction = engine.hold_command()
    old = engine.movement.pilots[0][0]
    frames = [engine.step(velocity, direction) for _ in range(3)]
    assert frames[1].truncated[0] and frames[2].reset[0]
    assert engine.movement.pilots[0][0] is not old
    assert frames[2].episode_step[0] == 0
    np.testing.assert_allclose(frames[2].uav["enu"][..., 2], 1000.0, atol=1e-3)


@pytest.mark.parametrize(("scenario", "agents", "worlds", "error", "match"), [
    ("no_such_scenario", 3, 1, ScenarioError, "unknown scenario"),
    ("wargame", 0, 1, ScenarioError, "count must be within"),
    ("wargame", 3, 0, ValueError, "n_worlds must be at least 1"),
])
def test_bad_input_is_refused_clearly(scenario: str, agents: int, worlds: int,
                                      error: type[Exception], match: str) -> None:
    with pytest.raises(error, match=match):
        make_engine("jsbsim", scenario, agents, worlds)


def test_a_scenario_too_slow_for_the_aircraft_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "slow.toml"
    path.write_text('name = "slow"\n[uav]\nv_min = 5.0\nv_max = 15.0\nv_initial = 10.0\n')
    with pytest.raises(ScenarioError, match=r"outside the J3Cub's 22\.0\.\.38\.0 m/s"):
        make_engine("jsbsim", str(path), None, 1)
