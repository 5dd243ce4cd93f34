"""Scenario families: the registry, its errors, the compiled observations against the numpy
oracle, and the partially observed wargame."""

from __future__ import annotations

import numpy as np
import pytest
from observation_oracle import ORACLES

from acs_bridge.local import LocalBackend
from agents.pilots.obs_view import ObservationView
from sim_server.config import ScenarioError, load_scenario, parse_scenario
from sim_server.engine import AcsEngine
from sim_server.env import make_env
from sim_server.families import FAMILIES, UnknownFamilyError, load_family
from sim_server.families.contract import PARTS
from sim_server.kernels.family import FamilyKernels
from sim_server.sensors import Scratch, relative_geometry
from tests.test_engine import east, place
from tests.test_pettingzoo import api_test

PO = {"name": "wargame_po", "radar_sensing_range_m": 3000.0}
"""The ``[family]`` table of a partially observed wargame with a 3 km sensing range."""


def po_engine(**tables: dict) -> AcsEngine:
    """A reset 2-UAV, 2-radar ``wargame_po`` engine (one world)."""
    table = {"name": "po", "uav": {"count": 2}, "radar": {"count": 2}, "family": PO, **tables}
    engine = AcsEngine(parse_scenario(table), 1)
    engine.reset(seed=0)
    return engine


@pytest.mark.parametrize("name", sorted(FAMILIES))
def test_every_family_module_has_its_card_and_parts(name: str) -> None:
    family = load_family(name)
    card = family.__doc__ or ""
    assert card.startswith(f"Family ``{name}``"), "a family module opens with its card"
    scenario = parse_scenario({"name": "x", "family": {"name": name}})
    fields = family.observation_fields(scenario)
    for field in fields:
        assert f"| `{field.name}`" in card, f"the card has no row for {field.name}"
    assert "**Reward**" in card
    assert all(hasattr(family, part) for part in PARTS)
    assert family.observation_units(scenario).shape == (sum(f.size for f in fields),)
    assert family.rules(scenario) == [] or all(ok for ok, _ in family.rules(scenario))
    engine = AcsEngine(scenario, 2)
    assert engine.info.observation == fields
    assert engine.info.details["family"]["name"] == name
    assert engine.reset(seed=1).obs.shape == (2, 3, sum(f.size for f in fields))


def test_the_default_family_is_the_wargame() -> None:
    for name in ("wargame", "spread"):
        scenario = load_scenario(name)
        assert scenario.family.name == "wargame"
        assert AcsEngine(scenario).info.details["family"] == {"name": "wargame"}


def test_the_built_in_families_are_the_modules_of_the_package() -> None:
    from pathlib import Path

    import sim_server.families as package

    modules = {p.stem for p in Path(package.__file__).parent.glob("*.py")}
    assert set(FAMILIES) == modules - {"__init__", "contract"}
    assert {"wargame", "wargame_po"} <= set(FAMILIES)


def test_a_module_that_is_not_a_family_is_refused_at_load() -> None:
    with pytest.raises(ScenarioError, match=r"'sim_server.sensors'.* lacks Options, "
                       r"Constants, rules, observation_fields"):
        parse_scenario({"name": "x", "family": {"name": "sim_server.sensors"}})
    with pytest.raises(ScenarioError, match=r"cannot import no_such\.module"):
        parse_scenario({"name": "x", "family": {"name": "no_such.module"}})


def test_unknown_family_is_a_clear_error() -> None:
    with pytest.raises(UnknownFamilyError, match=r"'nope'; known: \['wargame', 'wargame_po'\]"):
        load_family("nope")
    with pytest.raises(ScenarioError, match=r"f.toml: \[family\] unknown scenario family "
                       r"'nope'; known: \['wargame', 'wargame_po'\]"):
        parse_scenario({"name": "x", "family": {"name": "nope"}}, "f.toml")


@pytest.mark.parametrize(("family", "message"), [
    ({"name": "wargame_po", "range": 1.0}, "unknown key 'range'"),
    ({"name": "wargame", "radar_sensing_range_m": 1.0}, "unknown key 'radar_sensing_range_m'"),
    ({"name": "wargame_po", "radar_sensing_range_m": 0.0}, "must be positive"),
    ({"name": "wargame_po", "radar_sensing_range_m": float("inf")}, "must be finite"),
    ({"name": "wargame_po", "radar_sensing_range_m": "far"}, "must be float"),
    ({"name": 3}, "'name' must be str"),
    (3, r"\[family\] must be a table"),
])
def test_family_options_are_checked(family: object, message: str) -> None:
    with pytest.raises(ScenarioError, match=message):
        parse_scenario({"name": "x", "family": family})


def observe(scenario_table: dict, pos: list, radars: list) -> tuple[np.ndarray, ObservationView]:
    """The ``wargame_po`` observation of one world with UAVs at ``pos`` and ``radars``."""
    scenario = parse_scenario(scenario_table)
    k = 1
    pos_a = np.array([pos], float)
    radar_a = np.array([radars], float)
    target_a = np.full((k, scenario.n_targets, 2), 4000.0)
    geometry = relative_geometry(pos_a, radar_a, target_a, Scratch())
    obs = FamilyKernels(scenario).observe(pos_a, np.zeros_like(pos_a), radar_a, target_a,
                                          np.zeros((k, scenario.n_targets), bool), geometry.d2)
    view = ObservationView(AcsEngine(scenario).info)
    return obs, view


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("name", sorted(ORACLES))
def test_compiled_observations_equal_the_numpy_oracle(name: str, seed: int) -> None:
    """Random states of 1-8 worlds of 2-16 UAVs, 0-6 radars, 1-12 targets partly found: the
    family's compiled observation is the oracle's, bit for bit."""
    rng = np.random.default_rng(seed)
    n, r, t, k = (int(rng.integers(2, 17)), int(rng.integers(0, 7)), int(rng.integers(1, 13)),
                  int(rng.integers(1, 9)))
    family = {"name": name} | ({"radar_sensing_range_m": float(rng.uniform(500, 6000))}
                               if name == "wargame_po" else {})
    scenario = parse_scenario({"name": "x", "uav": {"count": n}, "radar": {"count": r},
                               "target": {"count": t}, "family": family})
    pos = rng.uniform(-6000, 6000, (k, n, 2))
    vel = rng.uniform(-35, 35, (k, n, 2))
    radar_xy, target_xy = rng.uniform(-5000, 5000, (k, r, 2)), rng.uniform(-5000, 5000, (k, t, 2))
    found = rng.random((k, t)) < 0.4
    geometry = relative_geometry(pos, radar_xy, target_xy, Scratch())
    got = FamilyKernels(scenario).observe(pos, vel, radar_xy, target_xy, found, geometry.d2)
    want = ORACLES[name](scenario, pos, vel, geometry, found)
    assert (got.dtype, got.shape) == (want.dtype, want.shape)
    assert got.tobytes() == want.tobytes()


def test_radars_beyond_the_sensing_range_are_masked_and_within_are_seen() -> None:
    table = {"name": "po", "uav": {"count": 2}, "radar": {"count": 3}, "family": PO}
    radars = [[3000.0, 0.0], [0.0, 3000.5], [-1000.0, -1000.0]]
    obs, view = observe(table, [[0.0, 0.0], [-1000.0, 1500.0]], radars)
    seen = view.get(obs, "radar_seen")[0]
    # UAV 0: the first radar exactly at the range (seen: <=), the second just beyond it
    assert seen[0].tolist() == [1.0, 0.0, 1.0]
    assert seen[1].tolist() == [0.0, 1.0, 1.0]    # 4.3 km, 1.8 km, 2.5 km
    rel = view.pairs(obs, "radar_rel")[0]         # (N, R, 2) km
    np.testing.assert_array_equal(rel[0, 1], [0.0, 0.0])
    np.testing.assert_array_equal(rel[1, 0], [0.0, 0.0])
    np.testing.assert_array_equal(rel[0, 0], np.float32([3.0, 0.0]))
    np.testing.assert_array_equal(rel[1, 1], np.float32([1.0, 1.5005]))
    assert obs.dtype == np.float32 and obs.shape == (1, 2, view.size)


def test_the_engine_masks_far_radars_after_a_step() -> None:
    e = po_engine()
    place(e, uavs=[[0, 0], [3000, 3000]], targets=[[2500, -4000], [-4000, 4000]],
          radars=[[-2000, 0], [-4000, 4000]])
    state = e.step(*east(e, 12.0))   # both fly 12 m east
    view = ObservationView(e.info)
    assert view.get(state.obs, "radar_seen")[0].tolist() == [[1.0, 0.0], [0.0, 0.0]]
    rel = view.pairs(state.obs, "radar_rel")[0]
    np.testing.assert_allclose(rel[0, 0], [-2.012, 0.0], rtol=1e-6)
    assert not rel[0, 1].any() and not rel[1].any()


def test_partial_observation_changes_nothing_but_the_radar_fields() -> None:
    """Same seed and commands: the same trajectory, rewards and events as the wargame;
    the observations differ only by the masked radars and the ``radar_seen`` flags."""
    full = LocalBackend(AcsEngine(load_scenario("wargame", agents=3), 2))
    part = LocalBackend(AcsEngine(load_scenario("wargame_po", agents=3), 2))
    rng = np.random.default_rng(3)
    a, b = full.reset(seed=9), part.reset(seed=9)
    views = ObservationView(full.info.engine), ObservationView(part.info.engine)
    for _ in range(60):
        for name in ("self_vel", "self_pos", "other_rel", "target_rel", "target_found"):
            np.testing.assert_array_equal(views[0].get(a.state.obs, name),
                                          views[1].get(b.state.obs, name))
        seen = views[1].get(b.state.obs, "radar_seen")[..., None] > 0
        np.testing.assert_array_equal(
            views[1].pairs(b.state.obs, "radar_rel"),
            np.where(seen, views[0].pairs(a.state.obs, "radar_rel"), np.float32(0)))
        np.testing.assert_array_equal(a.state.reward, b.state.reward)
        assert a.state.events == b.state.events
        direction = rng.normal(size=(2, 3, 3))
        a, b = full.step(np.full((2, 3), 30.0), direction), part.step(np.full((2, 3), 30.0),
                                                                      direction)


def test_wargame_po_runs_over_the_pettingzoo_env_in_process() -> None:
    env = make_env("wargame_po", 3)
    assert env.observation_space("uav_0").shape == (25 + 4,)
    api_test(env)
    env.close()
