"""Route distances (``[reward] route_distance``): lengths, and a field that leads round radars."""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

import numpy as np
import pytest

from sim_server.config import ScenarioError, load_scenario, parse_scenario
from sim_server.engine import AcsEngine
from sim_server.route_field import RouteField

ROUTE_SCENARIO = "study/scenarios/wargame-route.toml"
NO_RADAR = np.zeros((0, 2))


def field(radars: np.ndarray, target: tuple[float, float]) -> RouteField:
    """A one-world, one-target field of the 10 km area, radars of 1.5 km + 200 m margin."""
    routes = RouteField(10_000.0, 1_500.0, 200.0, 1, 1)
    routes.reset(np.array([0]), radars[None], np.array([[target]], float))
    return routes


def test_a_clear_route_is_the_straight_line_within_three_percent() -> None:
    routes = field(NO_RADAR, (300.0, -200.0))
    angles = np.linspace(0, 2 * np.pi, 73)
    pos = np.stack([300 + 4000 * np.cos(angles), -200 + 4000 * np.sin(angles)], -1)
    ratio = routes.distances(pos[None])[0, :, 0] / 4000
    assert ratio.min() >= 0.999 and ratio.max() <= 1.03


def test_a_route_round_a_radar_is_the_tangent_path_within_five_percent() -> None:
    routes = field(np.array([[0.0, 0.0]]), (3000.0, 0.0))
    r, a = 1700.0, 3000.0   # disc radius (range + margin), distance of both ends from it
    exact = 2 * np.sqrt(a * a - r * r) + r * (np.pi - 2 * np.arccos(r / a))
    got = routes.distances(np.array([[[-3000.0, 0.0]]]))[0, 0, 0]
    assert exact <= got <= 1.05 * exact


def test_inside_a_radar_the_route_leads_out_and_beyond_the_grid_it_adds_the_gap() -> None:
    routes = field(np.array([[0.0, 0.0]]), (4000.0, 0.0))
    inner, outer = routes.distances(np.array([[[0.0, 500.0], [0.0, 900.0]]]))[0, :, 0]
    assert inner > outer   # moving out of the disc shortens the route
    edge = 5000.0 + 2000.0   # the grid's edge (area half-size + pad)
    far = routes.distances(np.array([[[edge + 1000.0, 0.0], [edge, 0.0]]]))[0, :, 0]
    assert far[0] == pytest.approx(far[1] + 1000.0, abs=1e-3)


def test_following_the_field_keeps_uavs_out_of_the_radars() -> None:
    """Flying each UAV down the field of its nearest unfound target at full speed succeeds
    in most layouts: the shaping points round the radars (measured 95.5 % over 200 episodes,
    214 steps; the straight-line greedy policy succeeds in 16.9 %)."""
    scenario = load_scenario(ROUTE_SCENARIO, agents=3)
    engine = AcsEngine(scenario, 8)
    engine.reset(7)
    worlds, routes = engine.worlds, engine._routes
    ends: list[dict] = []
    h = np.array([25.0, 0.0])
    while len(ends) < 24:
        d = routes.distances(worlds.pos)
        target = np.argmin(np.where(worlds.found[:, None, :], np.inf, d), -1)[..., None]
        grad = np.stack([np.take_along_axis(routes.distances(worlds.pos + s) -
                                            routes.distances(worlds.pos - s), target, -1)[..., 0]
                         for s in (h, h[::-1])], -1)
        direction = np.zeros((*grad.shape[:2], 3))
        direction[..., :2] = -grad / (np.linalg.norm(grad, axis=-1, keepdims=True) + 1e-9)
        result = engine.step(np.full(grad.shape[:2], scenario.uav.v_max), direction)
        ends += [e for e in result.events if e["kind"] == "episode_end"]
    success = np.mean([e["reason"] == "terminated" and e["detected_uavs"] == 0 for e in ends])
    assert success >= 0.8


def test_the_reward_measures_route_distance_only_when_asked() -> None:
    route = load_scenario(ROUTE_SCENARIO, agents=3)
    plain = dataclasses.replace(route, reward=dataclasses.replace(route.reward,
                                                                  route_distance=False))
    rewards = []
    for scenario in (plain, route):
        engine = AcsEngine(scenario, 4)
        engine.reset(3)
        speed, direction = engine.hold_command()
        rewards.append(engine.step(speed, direction).reward)
    assert not np.allclose(rewards[0], rewards[1])
    assert AcsEngine(plain, 1)._routes is None


def test_a_negative_route_margin_is_refused() -> None:
    table = tomllib.loads(Path(ROUTE_SCENARIO).read_text())
    table["reward"]["route_margin_m"] = -1.0
    with pytest.raises(ScenarioError, match="route_margin_m must not be negative"):
        parse_scenario(table, "bad.toml")
