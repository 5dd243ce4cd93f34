"""The compiled (numba) engine step equals the numpy reference bit for bit.

Random scenarios of the three built-in kinds (wargame, wargame_po, spread: no radars), 1-64
worlds of 3-16 UAVs, short episodes (auto-resets), ranges and weights drawn so that arrivals,
detections and collisions happen, every optional reward term on and off, and commands steering
at the targets: every array of every step result (observations, rewards, flags, truth) has the
same dtype, shape and bytes, and the events are the same, in the same order. Both kernels run
the family's one compiled observation and reward; what is compared is the sensing around them
(numpy's against the compiled loop). No tolerance is needed anywhere: the one operation
whose numpy version differs from the C library's (``arctan2``, a SIMD approximation) is
computed by numpy before the kernel.
"""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest
from support import assert_identical, commands, trajectory

import sim_server.kernels as kernels
from acs_bridge.engine import StepResult
from acs_bridge.local import LocalBackend
from sim_server import dynamics
from sim_server import layout as reference_layout
from sim_server.config import Scenario, ScenarioError, load_scenario, parse_scenario
from sim_server.engine import AcsEngine
from sim_server.kernels import KernelUnavailableError, resolve_kernel
from sim_server.kernels import cache as kernel_cache
from sim_server.movement import KinematicMovement

pytest.importorskip("numba")

from sim_server.kernels import flight as compiled_flight
from sim_server.kernels import layout as compiled_layout
from sim_server.kernels.step import warm_up

FAMILIES = ("wargame", "wargame_po", "spread")
"""Scenario kinds drawn: the two families, and the wargame without radars."""


def random_scenario(rng: np.random.Generator) -> tuple[Scenario, int]:
    """A random feasible scenario and K, with short episodes and eventful ranges."""
    kind = FAMILIES[rng.integers(len(FAMILIES))]
    n = int(rng.integers(3, 17))
    surveillance = float(rng.uniform(150.0, 400.0) if n > 8 else rng.uniform(200.0, 800.0))
    table = {
        "name": f"random-{kind}",
        "uav": {"count": n, "surveillance_range_m": surveillance,
                "collision_range_m": float(rng.choice(
                    [0.0, 50.0, rng.uniform(100, 1500 if n <= 6 else 300)])),
                "accel_max": float(rng.uniform(0.5, 6.0)),
                "turn_rate_max_deg": float(rng.uniform(5.0, 90.0))},
        "radar": {"count": 0 if kind == "spread" else int(rng.choice([1, 2, 3, 4, 9])),
                  "detection_range_m": float(rng.uniform(500.0, 1500.0))},
        "target": {"min_start_distance_m": float(rng.uniform(100.0, 800.0))},
        "episode": {"max_steps": int(rng.integers(4, 60)), "dt": float(rng.uniform(0.5, 3.0))},
        "reward": {"progress_weight": float(rng.choice([0.0, 10.0, rng.uniform(0.1, 5.0)])),
                   "boundary_penalty": float(rng.choice([0.0, 1.0])),
                   "proximity_penalty": float(rng.choice([0.0, rng.uniform(0.1, 5.0)])),
                   "proximity_margin_m": float(rng.uniform(100.0, 1500.0)),
                   "collision_penalty": float(rng.uniform(0.0, 2.0)),
                   "arrival_bonus": float(rng.uniform(0.0, 20.0))},
    }
    if kind == "wargame_po":
        table["family"] = {"name": "wargame_po",
                           "radar_sensing_range_m": float(rng.uniform(500.0, 5000.0))}
    return parse_scenario(table), int(rng.choice([1, 2, 5, 16, 64]))


def steering(engine: AcsEngine, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Random speeds; directions at a random target of the UAV's world (often the same one
    for every UAV of the world, so that they meet), or random ones."""
    w = engine.worlds
    k, n = w.speed.shape
    u = engine.scenario.uav
    velocity = rng.uniform(u.v_min, u.v_max, (k, n))
    direction = rng.normal(size=(k, n, 3))
    if w.target_xy.shape[1]:
        aim = rng.integers(w.target_xy.shape[1], size=(k, n))
        if rng.random() < 0.5:
            aim[:] = aim[:, :1]
        toward = w.target_xy[np.arange(k)[:, None], aim] - w.pos
        steer = rng.random((k, n)) < 0.8
        direction[..., :2] = np.where(steer[..., None], toward, direction[..., :2])
    return velocity, direction


def assert_same_result(a: StepResult, b: StepResult, where: str) -> None:
    """Every array of two step results is equal bit for bit; the events are the same."""
    for name in ("obs", "reward", "terminated", "truncated", "episode", "episode_step",
                 "reset"):
        x, y = getattr(a, name), getattr(b, name)
        assert (x.dtype, x.shape) == (y.dtype, y.shape), f"{where}: {name}"
        assert x.tobytes() == y.tobytes(), f"{where}: {name} differs"
    for group in ("uav", "radar", "target"):
        x, y = getattr(a, group), getattr(b, group)
        assert x.keys() == y.keys()
        for key in x:
            assert (x[key].dtype, x[key].shape) == (y[key].dtype, y[key].shape)
            assert x[key].tobytes() == y[key].tobytes(), f"{where}: {group}.{key} differs"
    assert a.events == b.events, f"{where}: events differ"
    assert np.isfinite(a.obs).all() and np.isfinite(a.reward).all(), f"{where}: not finite"


def run_both(scenario: Scenario, k: int, seed: int, steps: int,
             **options: object) -> dict[str, int]:
    """Step a numpy and a numba engine side by side; compare each result; count events."""
    ref = AcsEngine(scenario, k, kernel="numpy", **options)
    fast = AcsEngine(scenario, k, kernel="numba", **options)
    assert fast._compiled is not None
    assert_same_result(ref.reset(seed), fast.reset(seed), "reset")
    rng = np.random.default_rng(seed)
    kinds: dict[str, int] = {}
    for step in range(steps):
        velocity, direction = steering(ref, rng)
        a, b = ref.step(velocity, direction), fast.step(velocity, direction)
        assert_same_result(a, b, f"{scenario.name} K={k} step {step}")
        for event in a.events:
            kinds[event["kind"]] = kinds.get(event["kind"], 0) + 1
    return kinds


@pytest.mark.parametrize("seed", range(24))
def test_random_scenarios_are_bit_identical(seed: int) -> None:
    scenario, k = random_scenario(np.random.default_rng(1000 + seed))
    kinds = run_both(scenario, k, seed, steps=60)
    assert kinds.get("reset", 0) > 0  # episodes are short: auto-resets are compared too


def test_every_event_kind_is_compared() -> None:
    """On an eventful scenario every kind of event occurs (the comparison is not idle)."""
    for family in ("wargame", "wargame_po"):
        scenario = parse_scenario({
            "name": "eventful", "family": {"name": family},
            "uav": {"count": 6, "collision_range_m": 300.0, "surveillance_range_m": 500.0},
            "radar": {"count": 4, "detection_range_m": 1500.0},
            "target": {"min_start_distance_m": 300.0},
            "episode": {"max_steps": 60, "dt": 2.0}})
        seen = run_both(scenario, 16, 8, steps=200)
        assert {"reset", "arrival", "detection", "collision", "episode_end"} <= seen.keys(), seen


@pytest.mark.parametrize("name", ["wargame", "wargame_po", "spread"])
def test_built_in_scenarios_long_run(name: str) -> None:
    scenario = load_scenario(name, agents=4)
    scenario = dataclasses.replace(scenario, episode=dataclasses.replace(
        scenario.episode, max_steps=150))
    kinds = run_both(scenario, 8, 3, steps=400)
    assert kinds.get("arrival", 0) > 0


def test_commands_of_any_layout_step_alike() -> None:
    """Read-only, float32, broadcast and strided commands give the reference's results."""
    scenario = load_scenario("wargame", agents=4)
    ref, fast = (AcsEngine(scenario, 3, kernel=kernel) for kernel in ("numpy", "numba"))
    assert_same_result(ref.reset(2), fast.reset(2), "reset")
    rng = np.random.default_rng(2)
    for step in range(12):
        velocity = rng.uniform(12.0, 35.0, (3, 4))
        direction = rng.normal(size=(3, 4, 3))
        if step % 4 == 1:
            velocity.flags.writeable = direction.flags.writeable = False
        elif step % 4 == 2:
            velocity, direction = velocity.astype(np.float32), direction.astype(np.float32)
        elif step % 4 == 3:
            velocity = np.float64(20.0) + np.zeros((3, 1))
            direction = np.asfortranarray(direction)
        assert_same_result(ref.step(velocity, direction), fast.step(velocity, direction),
                           f"step {step}")


def test_frames_through_the_stepper_are_identical() -> None:
    """Whole frames (applied commands, events, truth) in process, numpy against numba."""
    scenario = load_scenario("wargame", agents=3)
    scenario = dataclasses.replace(scenario, episode=dataclasses.replace(
        scenario.episode, max_steps=25))
    sequence = commands(4, 3, 80)
    runs = [trajectory(LocalBackend(AcsEngine(scenario, 4, kernel=kernel)), 11, sequence,
                       refuse_at=30) for kernel in ("numpy", "numba")]
    assert_identical(*runs)


class WrappedFlight:
    """A flight model that is not a :class:`KinematicFlight` (so the engine's movement flies)."""

    def __init__(self, inner: dynamics.KinematicFlight) -> None:
        self.inner = inner

    def step(self, *args: object) -> tuple[np.ndarray, np.ndarray]:
        return self.inner.step(*args)


def test_other_flight_models_keep_compiled_sensing() -> None:
    scenario = load_scenario("wargame", agents=5)
    u = scenario.uav
    flight = WrappedFlight(dynamics.KinematicFlight(u.v_min, u.v_max, u.accel_max,
                                                    math.radians(u.turn_rate_max_deg)))
    engine = AcsEngine(scenario, 3, movement=KinematicMovement(flight), kernel="numba")
    assert not engine._compiled.kinematic
    run_both(scenario, 3, 5, steps=80, movement=KinematicMovement(flight))


def test_route_distance_rewards_are_identical() -> None:
    pytest.importorskip("scipy")
    scenario = load_scenario("wargame", agents=3)
    if not hasattr(scenario.reward, "route_distance"):
        pytest.skip("no route distances in this version")
    scenario = dataclasses.replace(scenario, reward=dataclasses.replace(
        scenario.reward, route_distance=True, progress_weight=10.0))
    run_both(scenario, 2, 4, steps=60)


@pytest.mark.parametrize("seed", range(8))
def test_layouts_are_bit_identical(seed: int) -> None:
    """Same layouts and the same generator state after them, tight scenarios included
    (whole layouts drawn again), and the same error where no layout fits."""
    rng = np.random.default_rng(seed)
    for _ in range(6):
        n = int(rng.integers(1, 17))
        scenario = parse_scenario({
            "name": "layout", "area": {"size_m": float(rng.uniform(3000.0, 12000.0))},
            "uav": {"count": n, "collision_range_m": float(rng.uniform(0.0, 400.0)),
                    "surveillance_range_m": float(rng.uniform(100.0, 600.0))},
            "radar": {"count": int(rng.integers(0, 6)),
                      "detection_range_m": float(rng.uniform(300.0, 2000.0))},
            "target": {"count": int(rng.integers(0, 8)),
                       "min_start_distance_m": float(rng.uniform(0.0, 3000.0))}})
        draw_seed = int(rng.integers(1 << 30))
        a, b = np.random.default_rng(draw_seed), np.random.default_rng(draw_seed)
        try:
            ref = reference_layout.generate_layout(scenario, a)
        except ScenarioError as error:
            with pytest.raises(ScenarioError, match=re.escape(str(error))):
                compiled_layout.generate_layout(scenario, b)
            continue
        got = compiled_layout.generate_layout(scenario, b)
        for field in ("radar_xy", "target_xy", "uav_xy", "uav_heading"):
            x, y = getattr(ref, field), getattr(got, field)
            assert (x.dtype, x.shape, x.tobytes()) == (y.dtype, y.shape, y.tobytes()), field
        assert a.bit_generator.state == b.bit_generator.state


@pytest.mark.parametrize("radars", [1, 7, 8, 17, 64])
def test_proximity_penalty_is_compiled_and_identical(radars: int) -> None:
    """The proximity term runs on the default (compiled) kernel and sums the radars in
    numpy's order: sequential below 8 radars, pairwise blocks from 8 on."""
    scenario = parse_scenario({
        "name": "near-radars", "area": {"size_m": 30_000.0 if radars > 20 else 12_000.0},
        "uav": {"count": 4}, "radar": {"count": radars, "detection_range_m": 600.0},
        "reward": {"proximity_penalty": 2.5, "proximity_margin_m": 2_500.0},
        "episode": {"max_steps": 40}})
    assert AcsEngine(scenario).kernel == "numba"
    run_both(scenario, 4, radars, steps=60)


def test_the_study_scenario_with_proximity_is_identical() -> None:
    avoid = load_scenario("study/scenarios/wargame-avoid.toml", agents=3)
    assert avoid.reward.proximity_penalty and AcsEngine(avoid).kernel == "numba"
    run_both(avoid, 4, 6, steps=80)


def test_wrap_angle_matches_numpy_at_the_edges() -> None:
    two_pi = 2 * np.pi
    edges = np.array([-two_pi - np.pi, -two_pi, -np.pi, -0.0, 0.0, np.pi, two_pi, 3 * np.pi,
                      np.nextafter(np.pi, 0), np.nextafter(-np.pi, 0), 1e-300, -1e-300,
                      np.nextafter(3 * np.pi, 0), 123.456, -987.654])
    rng = np.random.default_rng(0)
    angles = np.concatenate([edges, rng.uniform(-3 * np.pi, 3 * np.pi, 10_000)])
    compiled = np.array([compiled_flight.wrap_angle(a) for a in angles[:200]])
    for size in (1, len(angles)):  # numpy's small-array and large-array paths
        ref = np.concatenate([dynamics.wrap_angle(angles[i:i + size])
                              for i in range(0, 200, size)])[:200]
        assert compiled.tobytes() == ref.tobytes()


def test_flight_kernel_matches_kinematic_flight() -> None:
    rng = np.random.default_rng(1)
    k, n = 64, 16
    model = dynamics.KinematicFlight(12.0, 35.0, 3.0, np.radians(15.0))
    for dt in (0.1, 1.0, 7.0):
        speed = rng.uniform(12.0, 35.0, (k, n))
        heading = rng.uniform(-np.pi, np.pi, (k, n))
        heading[0, :4] = [-np.pi, 0.0, -0.0, np.nextafter(np.pi, 0)]
        v_cmd = rng.uniform(0.0, 50.0, (k, n))
        direction = rng.normal(size=(k, n, 3))
        live = rng.random(k) < 0.7
        pos = rng.uniform(-5000, 5000, (k, n, 2))
        ref_speed, ref_heading = model.step(speed, heading, v_cmd, direction, dt)
        wanted = np.arctan2(direction[..., 1], direction[..., 0])
        out = [np.empty((k, n)), np.empty((k, n)), np.empty((k, n, 2)), np.empty((k, n, 2))]
        compiled_flight.fly(speed, heading, pos, v_cmd, wanted, live, dt, model.accel_max * dt,
                            model.turn_rate_max * dt, model.v_min, model.v_max, *out)
        assert out[0].tobytes() == np.where(live[:, None], ref_speed, speed).tobytes()
        assert out[1].tobytes() == np.where(live[:, None], ref_heading, heading).tobytes()


def test_kernel_choice() -> None:
    wargame = load_scenario("wargame")
    assert resolve_kernel(None, wargame) == "numba"
    assert AcsEngine(wargame).kernel == "numba"
    assert AcsEngine(wargame, kernel="numpy")._compiled is None
    with pytest.raises(ValueError, match="unknown kernel 'fortran'"):
        AcsEngine(wargame, kernel="fortran")


def test_missing_numba_falls_back_or_says_so(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(kernels, "numba_available", lambda: False)
    wargame = load_scenario("wargame")
    assert resolve_kernel(None, wargame) == "numpy"
    with pytest.raises(KernelUnavailableError, match="numba is not installed"):
        resolve_kernel("numba", wargame)


def test_cache_falls_back_where_the_source_is_read_only(monkeypatch: pytest.MonkeyPatch,
                                                       tmp_path) -> None:
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert kernel_cache.cache_dir() is None  # the source folder is writable here
    writable = kernel_cache._writable
    monkeypatch.setattr(kernel_cache, "_writable",
                        lambda folder: folder != kernel_cache.SOURCE_DIR / "__pycache__"
                        and writable(folder))
    assert kernel_cache.cache_dir() == tmp_path / "acs-gateway" / "numba"
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "mine"))
    assert kernel_cache.cache_dir() == tmp_path / "mine"


def test_warm_up_reports_compile_time() -> None:
    report = warm_up()
    assert report.seconds > 0
    assert "numba kernels" in report.line()


def test_server_logs_the_kernel_and_refuses_it_elsewhere(caplog: pytest.LogCaptureFixture,
                                                         capsys: pytest.CaptureFixture) -> None:
    from apps import server as cli

    with caplog.at_level("INFO", logger="acs.server"):
        cli.log_kernel(AcsEngine(load_scenario("wargame"), kernel="numba"))
        cli.log_kernel(AcsEngine(load_scenario("wargame"), kernel="numpy"))
    lines = [r.getMessage() for r in caplog.records]
    assert lines[0].startswith("kernel numba: numba kernels ") and " in " in lines[0]
    assert lines[1] == "kernel numpy"
    assert cli.main(["--engine", "mpe", "--scenario", "simple_spread", "--kernel", "numba"]) == 2
    assert "has no kernel choice" in capsys.readouterr().err
