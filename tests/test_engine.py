"""The built-in engine: rewards, arrivals, detections, collisions, episode ends, auto-reset."""

import numpy as np
import pytest

from acs_bridge.engine import STATUS_ARRIVED, STATUS_DETECTED, STATUS_WAS_DETECTED
from acs_bridge.stepper import Stepper
from agents.pilots.obs_view import ObservationView
from sim_server.config import load_scenario, parse_scenario
from sim_server.engine import AcsEngine


def engine_with(n_worlds: int = 1, **tables: dict) -> AcsEngine:
    table = {"name": "t", "uav": {"count": 2}, "radar": {"count": 1}, **tables}
    engine = AcsEngine(parse_scenario(table), n_worlds)
    engine.reset(seed=0)
    return engine


def place(engine: AcsEngine, uavs: list, targets: list, radars: list, heading: float = 0.0
          ) -> None:
    """Put entities where a test wants them (world 0), flying at heading with v_min speed."""
    w = engine.worlds
    w.pos[0] = uavs
    w.target_xy[0] = targets
    w.radar_xy[0] = radars
    w.heading[0] = heading
    w.speed[0] = engine.scenario.uav.v_min


def east(engine: AcsEngine, speed: float) -> tuple[np.ndarray, np.ndarray]:
    k, n = engine.worlds.speed.shape
    direction = np.zeros((k, n, 3))
    direction[..., 0] = 1.0
    return np.full((k, n), speed), direction


def test_reward_matches_hand_computation() -> None:
    e = engine_with()
    place(e, uavs=[[0, 0], [3000, 3000]], targets=[[2000, 0], [3000, 4000]], radars=[[-4000, 0]])
    result = e.step(*east(e, 12.0))  # both fly 12 m east
    d0 = min(np.hypot(2000 - 12, 0), np.hypot(3000 - 12, 4000)) / 1000
    d1 = min(np.hypot(2000 - 3012, -3000), np.hypot(3000 - 3012, 1000)) / 1000
    np.testing.assert_allclose(result.reward[0], [-d0, -d1], rtol=1e-6)
    assert not result.terminated[0] and not result.truncated[0]


def test_arrival_detection_and_collision_events_and_penalties() -> None:
    e = engine_with()
    place(e, uavs=[[0, 0], [20, 0]], targets=[[250, 0], [4000, 4000]], radars=[[0, 1400]])
    result = e.step(*east(e, 12.0))
    kinds = sorted(ev["kind"] for ev in result.events)
    assert kinds == ["arrival", "collision", "detection", "detection"]
    arrival = next(ev for ev in result.events if ev["kind"] == "arrival")
    assert arrival["target"] == 0 and arrival["uav"] == "uav_1"  # uav_1 is closer (at 32 m)
    far = np.hypot(4000 - 12, 4000) / 1000, np.hypot(4000 - 32, 4000) / 1000
    # collision -1, detection -1, arrival +10 for uav_1
    np.testing.assert_allclose(result.reward[0], [-far[0] - 2, -far[1] - 2 + 10], rtol=1e-6)
    status = result.uav["status"][0]
    assert status[1] & STATUS_ARRIVED and status[0] & STATUS_DETECTED
    assert result.target["found"][0].tolist() == [True, False]
    again = e.step(*east(e, 12.0))  # still in range and in contact: no new events
    assert [ev["kind"] for ev in again.events] == []


def test_termination_then_next_step_auto_reset() -> None:
    e = engine_with()
    place(e, uavs=[[0, 0], [3000, 0]], targets=[[100, 0], [3100, 0]], radars=[[-4000, -4000]])
    done = e.step(*east(e, 12.0))
    assert done.terminated[0] and not done.truncated[0]
    end = [ev for ev in done.events if ev["kind"] == "episode_end"]
    assert end == [{"world": 0, "kind": "episode_end", "reason": "terminated", "steps": 1,
                    "arrivals": 2, "detected_uavs": 0}]
    fresh = e.step(*east(e, 12.0))
    assert fresh.reset[0] and fresh.episode[0] == 1 and fresh.episode_step[0] == 0
    assert not fresh.target["found"][0].any() and np.all(fresh.reward[0] == 0)
    assert not fresh.terminated[0]


def test_truncation_at_the_step_limit() -> None:
    e = engine_with(episode={"max_steps": 5})
    place(e, uavs=[[0, 0], [0, 1000]], targets=[[4000, 4000], [-4000, 4000]],
          radars=[[-4000, -4000]])
    for _ in range(4):
        assert not e.step(*east(e, 12.0)).truncated[0]
    last = e.step(*east(e, 12.0))
    assert last.truncated[0] and not last.terminated[0] and last.episode_step[0] == 5


def test_was_detected_is_sticky_for_the_episode() -> None:
    e = engine_with()
    place(e, uavs=[[0, 1480], [3000, 0]], targets=[[4000, 4000], [-4000, 4000]],
          radars=[[0, 0]], heading=np.pi / 2)
    k, n = e.worlds.speed.shape
    north = np.zeros((k, n, 3))
    north[..., 1] = 1
    first = e.step(np.full((k, n), 12.0), north)
    assert first.uav["status"][0, 0] & STATUS_DETECTED
    later = e.step(np.full((k, n), 12.0), north)
    assert not later.uav["status"][0, 0] & STATUS_DETECTED
    assert later.uav["status"][0, 0] & STATUS_WAS_DETECTED


@pytest.mark.parametrize("name", ["wargame", "spread"])
def test_observation_fields_hold_what_they_say(name: str) -> None:
    e = AcsEngine(load_scenario(name, agents=4), 3)
    state = e.reset(seed=7)
    view = ObservationView(e.info)
    assert state.obs.shape == (3, 4, e.info.obs_size) and state.obs.dtype == np.float32
    pos = e.worlds.pos
    np.testing.assert_allclose(view.get(state.obs, "self_pos"), pos / 1000, rtol=1e-6)
    others = view.pairs(state.obs, "other_rel")[:, 0]  # agent 0 sees agents 1..3
    np.testing.assert_allclose(others, (pos[:, 1:] - pos[:, :1]) / 1000, rtol=1e-5, atol=1e-6)
    targets = view.pairs(state.obs, "target_rel")[:, 2]
    np.testing.assert_allclose(targets, (e.worlds.target_xy - pos[:, 2:3]) / 1000, rtol=1e-5,
                               atol=1e-6)
    assert view.get(state.obs, "radar_rel").shape[-1] == 2 * e.info.n_radars
    speed = np.hypot(*view.get(state.obs, "self_vel").transpose(2, 0, 1)) * e.info.v_max
    np.testing.assert_allclose(speed, e.scenario.uav.v_initial, rtol=1e-6)


def test_hold_command_keeps_speed_and_heading() -> None:
    e = AcsEngine(load_scenario("wargame"), 2)
    start = e.reset(seed=1)
    stepper_free = e.step(*e.hold_command())
    np.testing.assert_allclose(np.linalg.norm(stepper_free.uav["vel_enu"], axis=-1),
                               e.scenario.uav.v_initial, rtol=1e-6)
    moved = stepper_free.uav["enu"] - start.uav["enu"]
    np.testing.assert_allclose(moved, start.uav["vel_enu"] * e.scenario.episode.dt, atol=1e-4)


def test_refused_command_changes_nothing() -> None:
    from acs_bridge.messages import Command
    from acs_bridge.schema import ProtocolError

    e = AcsEngine(load_scenario("wargame"), 1)
    stepper = Stepper(e, "t")
    before = stepper.reset(seed=3)
    bad = Command("a", 0, e.names, np.full((1, 3), np.nan), np.ones((1, 3, 3)))
    with pytest.raises(ProtocolError):
        stepper.step(bad)
    assert stepper.tick == 0
    np.testing.assert_array_equal(e.worlds.pos, before.state.uav["enu"][..., :2])
