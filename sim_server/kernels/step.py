"""``AcsEngine.step`` on the compiled kernels: the Python glue around two kernel calls.

A step resets the worlds that ended last step (each reset world's layout is drawn by
:func:`sim_server.kernels.layout.generate_layout`, one compiled call per reset world, only on
a tick with resets), flies (:func:`~sim_server.kernels.flight.fly`, or the engine's own
:class:`Movement` when it is not the kinematic one), starts the UAV geodesy (as the numpy step
does: a helper thread for large batches), then senses, rewards and observes every world in one
call (the family's copy of :func:`~sim_server.kernels.sense.sense`). No Python loop runs over
worlds or UAVs on a tick without resets; the only loops left are over the step's events, each
turned into its event map, and, on a tick with resets, ``BatchedWorlds.reset_worlds``'s over the
reset worlds.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from acs_bridge import events
from acs_bridge.engine import StepResult
from acs_bridge.events import Event
from sim_server.dynamics import KinematicFlight
from sim_server.kernels import cache
from sim_server.kernels.family import as_float64
from sim_server.kernels.flight import fly
from sim_server.kernels.layout import draw_layouts, generate_layout
from sim_server.kernels.specialise import copies, specialised_families
from sim_server.movement import KinematicMovement
from sim_server.sensors import squared_range
from sim_server.world import UavGeodesy

if TYPE_CHECKING:
    from sim_server.engine import AcsEngine

@dataclass(frozen=True)
class CompileReport:
    """How long the kernels took to be ready in this process, and whether from the cache."""

    seconds: float
    """Wall time of the first calls (compiling, or loading from numba's cache)."""
    cached: bool
    """Every kernel was loaded from the on-disk cache (nothing compiled)."""
    cache_dir: str
    """Where numba keeps the compiled kernels."""

    def line(self) -> str:
        """One line for a log."""
        how = "loaded from cache" if self.cached else "compiled"
        return f"numba kernels {how} in {self.seconds:.2f} s (cache {self.cache_dir})"


_REPORT: list[CompileReport] = []
"""The process's :class:`CompileReport`, once :func:`warm_up` ran."""


def warm_up() -> CompileReport:
    """Compile (or load) every kernel once per process by stepping a tiny engine of each
    family an engine was made for so far (a server's scenario's: its engine exists when the
    server logs this), or of every built-in family (``sim_server.families.FAMILIES``) when
    none was; report it. A family whose options have no defaults is left to its first step."""
    if _REPORT:
        return _REPORT[0]
    from sim_server.config import ScenarioError, parse_scenario
    from sim_server.engine import AcsEngine
    from sim_server.families import FAMILIES

    start = time.perf_counter()
    for family in specialised_families() or list(FAMILIES.values()):
        try:
            tiny = parse_scenario({"name": "warm-up", "uav": {"count": 2},
                                   "radar": {"count": 1}, "family": {"name": family}})
        except ScenarioError:
            continue
        engine = AcsEngine(tiny, 1, kernel="numba")
        engine.reset(0)
        engine.step(*engine.hold_command())
    seconds = time.perf_counter() - start
    kernels = (fly, draw_layouts, *copies())
    hits = sum(sum(kernel.stats.cache_hits.values()) for kernel in kernels)
    misses = sum(sum(kernel.stats.cache_misses.values()) for kernel in kernels)
    _REPORT.append(CompileReport(seconds, hits > 0 and misses == 0, cache.where()))
    return _REPORT[0]


class CompiledStep:
    """The compiled step of one :class:`~sim_server.engine.AcsEngine` (its state, its arrays)."""

    def __init__(self, engine: AcsEngine) -> None:
        s = engine.scenario
        self.engine = engine
        flight = getattr(engine.movement, "flight", None)
        self.kinematic = (type(engine.movement) is KinematicMovement
                          and type(flight) is KinematicFlight)
        """Fly with :func:`fly` (else with ``engine.movement``)."""
        self.flight = flight
        self.family = engine.family_kernels
        """The family's compiled parts (its ``sense``, units, weights and constants)."""
        self.sense = self.family.sense
        u = s.uav
        self.ranges = np.array([squared_range(u.collision_range_m),  # sense.RANGES
                                squared_range(s.radar.detection_range_m),
                                squared_range(u.surveillance_range_m)])
        k, n, t = engine.worlds.n_worlds, u.count, s.n_targets
        self.arrivals = np.zeros((k * t, 3), np.int64)
        self.detections = np.zeros((k * n, 3), np.int64)
        self.collisions = np.zeros((k * (n * (n - 1) // 2), 3), np.int64)
        self.no_goal = np.zeros((0, 0, 0))
        engine.worlds.generate_layout = generate_layout

    def step(self, velocity: np.ndarray, direction: np.ndarray) -> StepResult:
        """What ``AcsEngine.step`` returns, from the kernels."""
        e = self.engine
        w, s = e.worlds, e.scenario
        resetting, any_reset, happened = e.reset_ended()
        live = ~resetting
        vel = self._move(live, any_reset, velocity, direction, s.episode.dt)
        geodesy = e.movement.geodesy(w)  # overlaps with sensing on large batches
        return self._sense(resetting, vel, happened, geodesy)

    def _move(self, live: np.ndarray, any_reset: bool, velocity: np.ndarray,
              direction: np.ndarray, dt: float) -> np.ndarray:
        """Fly the live worlds; return the (K, N, 2) velocity of the new state."""
        w = self.engine.worlds
        if not self.kinematic:
            vel = self.engine.movement.move(w, live, any_reset, velocity, direction, dt)
            return as_float64(vel, w.pos.shape)
        f = self.flight
        shape = w.speed.shape
        v_cmd = as_float64(velocity, shape)
        # numpy's arctan2 (SIMD) is the reference: computed here, not in the kernel
        wanted = as_float64(np.arctan2(direction[..., 1], direction[..., 0]), shape)
        speed, heading = np.empty(shape), np.empty(shape)
        pos, vel = np.empty(w.pos.shape), np.empty(w.pos.shape)
        fly(w.speed, w.heading, w.pos, v_cmd, wanted, live, dt, f.accel_max * dt,
            f.turn_rate_max * dt, float(f.v_min), float(f.v_max), speed, heading, pos, vel)
        w.speed, w.heading, w.pos = speed, heading, pos  # replaced, as the reference does
        return vel

    def _sense(self, resetting: np.ndarray, vel: np.ndarray, happened: list[Event],
               geodesy: Callable[[], UavGeodesy]) -> StepResult:
        """Run :func:`sense` on the moved state and package the result."""
        e = self.engine
        w, s = e.worlds, e.scenario
        k, n = w.speed.shape
        routes = getattr(e, "_routes", None)
        goal = self.no_goal if routes is None else np.square(routes.distances(w.pos))
        reward = np.empty((k, n), np.float32)
        terminated, truncated = np.empty(k, bool), np.empty(k, bool)
        status = np.empty((k, n), np.uint8)
        vel_enu = np.empty((k, n, 3), np.float32)
        f = self.family
        obs = np.empty((k, n, f.unit.size), np.float32)
        n_arr, n_det, n_col = self.sense(
            resetting, w.pos, vel, w.radar_xy, w.target_xy, goal, routes is not None,
            self.ranges, float(s.radar.detection_range_m), f.weights, f.constants,
            s.area.size_m / 2, s.episode.max_steps, f.unit, w.found, w.detected,
            w.was_detected, w.arrived, w.contacts, w.episode_step, e._nearest, w.done,
            reward, terminated, truncated, status, vel_enu, obs,
            self.arrivals, self.detections, self.collisions)
        names = e.names
        if n_arr:
            happened.extend(events.arrival(world, names[uav], target)
                            for world, uav, target in self.arrivals[:n_arr].tolist())
        if n_det:
            happened.extend(events.detection(world, names[uav], radar)
                            for world, uav, radar in self.detections[:n_det].tolist())
        if n_col:
            happened.extend(events.collision(world, names[i], names[j])
                            for world, i, j in self.collisions[:n_col].tolist())
        if w.done.any():
            happened.extend(events.episode_end(world, terminated[world], w.episode_step[world],
                                               w.found[world].sum(),
                                               w.was_detected[world].sum())
                            for world in np.flatnonzero(w.done))
        enu, ecef, lla = geodesy()
        return StepResult(
            obs=obs, reward=reward, terminated=terminated, truncated=truncated,
            episode=w.episode.copy(), episode_step=w.episode_step.copy(), reset=resetting,
            uav={"enu": enu, "lla": lla, "ecef": ecef, "vel_enu": vel_enu, "status": status},
            radar=w.radar_truth, target={**w.target_truth, "found": w.found.copy()},
            events=happened)
