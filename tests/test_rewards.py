"""The optional reward terms: progress toward the nearest unfound target, and leaving the area."""

import numpy as np
import pytest

from tests.test_engine import east, engine_with, place

PROGRESS = {"progress_weight": 10.0, "collision_penalty": 0.0, "detection_penalty": 0.0}


def test_progress_term_is_the_distance_closed_in_the_step() -> None:
    e = engine_with(reward=PROGRESS)
    place(e, uavs=[[0, 0], [3000, 3000]], targets=[[2000, 0], [3000, 4000]], radars=[[-4000, 0]])
    e.step(*east(e, 12.0))   # settle: the engine's "previous distance" is now of this layout
    before = [np.hypot(2000 - 12, 0), np.hypot(3000 - 3012, 1000)]
    result = e.step(*east(e, 12.0))
    after = [np.hypot(2000 - 24, 0), np.hypot(3000 - 3024, 1000)]
    progress = np.subtract(before, after)
    expected = -np.asarray(after) / 1000 + 10.0 * progress / 1000
    np.testing.assert_allclose(result.reward[0], expected, rtol=1e-5)
    assert progress[0] > 0 > progress[1]   # uav_0 closes in, uav_1 flies past its target


def test_finding_a_target_is_not_a_loss_of_progress() -> None:
    e = engine_with(reward={**PROGRESS, "arrival_bonus": 0.0})
    place(e, uavs=[[0, 0], [-3000, -3000]], targets=[[324, 0], [4000, 4000]],
          radars=[[0, -4000]])
    e.step(*east(e, 12.0))   # uav_0 at 12 m, target 0 at 312 m: out of range
    result = e.step(*east(e, 12.0))
    assert any(ev["kind"] == "arrival" for ev in result.events)
    # progress of uav_0 is measured to target 0 (unfound when the step began): +12 m
    nearest_next = np.hypot(4000 - 24, 4000)
    np.testing.assert_allclose(result.reward[0, 0], -nearest_next / 1000 + 10 * 12 / 1000,
                               rtol=1e-5)


def test_boundary_penalty_only_outside_the_square() -> None:
    e = engine_with(reward={"boundary_penalty": 2.0, "detection_penalty": 0.0})
    place(e, uavs=[[4990, 0], [0, -4000]], targets=[[0, 4000], [-4000, 0]], radars=[[0, 0]])
    result = e.step(*east(e, 12.0))   # uav_0 crosses x = 5000 m, uav_1 stays inside
    d = [min(np.hypot(0 - 5002, 4000), np.hypot(-4000 - 5002, 0)),
         min(np.hypot(0 - 12, 8000), np.hypot(-4000 - 12, 4000))]
    np.testing.assert_allclose(result.reward[0], [-d[0] / 1000 - 2.0, -d[1] / 1000], rtol=1e-5)


def test_terms_are_off_by_default() -> None:
    e = engine_with()
    assert e.scenario.reward.progress_weight == 0 and e.scenario.reward.boundary_penalty == 0


def test_radar_proximity_counts_depth_into_the_margin_of_every_radar() -> None:
    from sim_server.rewards import radar_proximity

    d = np.array([[[2100.0, 1750.0, 1500.0, 1000.0]]])   # 1 world, 1 UAV, 4 radars
    depth = radar_proximity(d ** 2, 1500.0, 500.0)
    assert depth.shape == (1, 1)
    assert depth[0, 0] == pytest.approx(0.0 + 0.5 + 1.0 + 2.0)


def test_the_proximity_penalty_is_charged_only_when_weighted() -> None:
    import dataclasses

    from sim_server.config import load_scenario
    from sim_server.engine import AcsEngine

    avoid = load_scenario("study/scenarios/wargame-avoid.toml", agents=3)
    off = dataclasses.replace(avoid, reward=dataclasses.replace(avoid.reward,
                                                                proximity_penalty=0.0))
    rewards = []
    for scenario in (off, avoid):
        engine = AcsEngine(scenario, 16)
        engine.reset(5)
        speed, direction = engine.hold_command()
        for _ in range(60):
            result = engine.step(speed, direction)
        rewards.append(result.reward)
    assert (rewards[1] <= rewards[0] + 1e-6).all() and (rewards[1] < rewards[0]).any()


def oracle_reward(cfg, nearest, colliding, detected, arrivals, progress, outside, proximity):
    """The wargame's reward as whole-array numpy arithmetic (the tests' oracle)."""
    value = (-nearest / cfg.distance_scale_m - cfg.collision_penalty * colliding
             - cfg.detection_penalty * detected + cfg.arrival_bonus * arrivals)
    if cfg.progress_weight:
        value = value + cfg.progress_weight * progress / cfg.distance_scale_m
    if cfg.boundary_penalty:
        value = value - cfg.boundary_penalty * outside
    if cfg.proximity_penalty:
        value = value - cfg.proximity_penalty * proximity
    return value.astype(np.float32)


@pytest.mark.parametrize("seed", range(8))
def test_compiled_reward_equals_the_numpy_oracle(seed: int) -> None:
    """Random weights (each optional term on or off, negative ones too) and random terms:
    the family's compiled reward, as the engine calls it, is the oracle's bit for bit."""
    from sim_server.config import parse_scenario
    from sim_server.kernels.family import FamilyKernels

    rng = np.random.default_rng(seed)
    weights = {name: float(rng.choice([0.0, rng.normal(0.0, 5.0)])) for name in (
        "collision_penalty", "detection_penalty", "arrival_bonus", "progress_weight",
        "boundary_penalty", "proximity_penalty")}
    weights["distance_scale_m"] = float(rng.uniform(1.0, 5000.0))
    for family in ("wargame", "wargame_po"):
        scenario = parse_scenario({"name": "x", "reward": weights, "family": {"name": family}})
        k, n = 7, 5
        terms = (rng.uniform(0, 9000, (k, n)), rng.random((k, n)) < 0.3,
                 rng.random((k, n)) < 0.3, rng.integers(0, 3, (k, n)).astype(float),
                 rng.normal(0, 30, (k, n)), rng.random((k, n)) < 0.3,
                 rng.uniform(0, 4, (k, n)))
        got = FamilyKernels(scenario).reward(*terms)
        want = oracle_reward(scenario.reward, *terms)
        assert got.dtype == np.float32 and got.tobytes() == want.tobytes()
