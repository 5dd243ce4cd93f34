"""The radar-aware planner: paths that stay out of radar range, and the ceiling it sets."""

from __future__ import annotations

import numpy as np
import pytest

from acs_bridge.local import LocalBackend
from agents.pilots.planner import RadarAwarePlanner, WorldPlan, clear_segments
from sim_server.config import load_scenario
from sim_server.engine import AcsEngine
from study.in_process import summary_in_process


def test_clear_segments_sees_a_crossing_and_a_miss() -> None:
    centres, radii = np.array([[0.0, 0.0]]), np.array([100.0])
    a = np.array([[-500.0, 0.0], [-500.0, 150.0], [-500.0, 0.0]])
    b = np.array([[500.0, 0.0], [500.0, 150.0], [-200.0, 0.0]])
    assert clear_segments(a, b, centres, radii).tolist() == [False, True, True]


def test_a_path_around_a_radar_is_longer_than_the_straight_line_and_stays_outside() -> None:
    plan = WorldPlan.build(np.array([[0.0, 0.0]]), np.array([1500.0]),
                           np.array([[3000.0, 0.0]]), margin_m=200.0, sides=32)
    start = np.array([[-3000.0, 0.0]])
    cost, waypoint = plan.costs(start, np.array([0]))
    assert 6000.0 < cost[0, 0] < 6000.0 * 1.3
    assert np.linalg.norm(waypoint[0, 0]) >= 1700.0          # a vertex of the disc, not inside
    assert clear_segments(start[0], waypoint[0, 0], plan.centres, plan.radii)


def test_an_enclosed_target_is_unreachable() -> None:
    ring = 1800.0 * np.stack([np.cos(a := np.linspace(0, 2 * np.pi, 8, endpoint=False)),
                              np.sin(a)], axis=-1)
    plan = WorldPlan.build(ring, np.full(8, 1500.0), np.array([[0.0, 0.0]]),
                           margin_m=200.0, sides=16)
    cost, _ = plan.costs(np.array([[-4500.0, 0.0]]), np.array([0]))
    assert np.isinf(cost[0, 0])


@pytest.mark.parametrize("agents", [3, 4])
def test_the_planner_finds_every_target_unseen_in_seeded_episodes(agents: int) -> None:
    backend = LocalBackend(AcsEngine(load_scenario("wargame", agents=agents), n_worlds=4))
    report = summary_in_process(backend, RadarAwarePlanner(backend.info.engine), 12, seed=3)
    assert report["arrivals_per_episode"] == agents
    assert report["detections_per_episode"] == 0.0
    assert report["steps_per_episode"] < 300


def test_the_planner_refuses_an_engine_without_what_it_needs() -> None:
    info = LocalBackend(AcsEngine(load_scenario("wargame", agents=3))).info.engine
    stripped = type(info)(**{**info.__dict__, "details": {}})
    with pytest.raises(ValueError, match="radar ranges"):
        RadarAwarePlanner(stripped)
