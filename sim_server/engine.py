"""The built-in ACS-like engine: K batched worlds of UAVs, radars and targets.

One step, for every world not being reset: fly (flight model), sense (arrivals, detections,
collisions), reward, and decide termination (every target found) or truncation (step limit).
A world whose episode ended on the previous step is reset instead (next-step auto-reset).
The scenario's family (``sim_server.families``) builds the observation and combines the
sensed terms into the reward, by its compiled functions (:mod:`sim_server.kernels.family`),
the same ones the compiled step runs; everything else is the same for every family.
"""

from __future__ import annotations

import numpy as np

from acs_bridge import events
from acs_bridge.engine import Engine, EngineInfo, StepResult
from acs_bridge.events import Event
from acs_bridge.geodesy import LocalFrame
from sim_server.config import Scenario
from sim_server.dynamics import FlightModel, KinematicFlight
from sim_server.families import load_family
from sim_server.kernels import resolve_kernel
from sim_server.kernels.family import FamilyKernels
from sim_server.movement import KinematicMovement, Movement
from sim_server.rewards import nearest_unfound, outside_area, radar_proximity
from sim_server.route_field import RouteField
from sim_server.sensors import Geometry, Scratch, fold, relative_geometry, squared_range
from sim_server.world import BatchedWorlds, UavGeodesy

ENGINE_NAME = "acs-like"
"""``info.engine`` of this engine, and its ``--engine`` name."""


def uav_names(n: int) -> tuple[str, ...]:
    """The UAV ids of a scenario with ``n`` UAVs."""
    return tuple(f"uav_{i}" for i in range(n))


class AcsEngine(Engine):
    """The ACS-like engine over ``n_worlds`` copies of one scenario.

    ``movement`` flies the UAVs (default: :class:`KinematicMovement` of ``flight``, by default
    the scenario's :class:`KinematicFlight`); it is told of every world reset. ``kernel``
    computes the step: ``"numpy"`` (this module, the reference) or ``"numba"`` (compiled,
    the same bits: :mod:`sim_server.kernels`); None: numba where it is installed.
    """

    def __init__(self, scenario: Scenario, n_worlds: int = 1,
                 flight: FlightModel | None = None, movement: Movement | None = None,
                 kernel: str | None = None) -> None:
        if n_worlds < 1:
            raise ValueError(f"n_worlds must be at least 1, got {n_worlds}")
        self.kernel = resolve_kernel(kernel, scenario)
        """The kernel computing the step, a name of ``sim_server.kernels.KERNELS``."""
        u = scenario.uav
        self.scenario = scenario
        self.movement = movement or KinematicMovement(
            flight or KinematicFlight(u.v_min, u.v_max, u.accel_max,
                                      np.radians(u.turn_rate_max_deg)))
        self.frame = LocalFrame(scenario.origin.lat, scenario.origin.lon, scenario.origin.alt)
        self.worlds = BatchedWorlds(scenario, n_worlds, self.frame)
        self.worlds.on_reset.append(self.movement.reset)
        n, r, t = u.count, scenario.radar.count, scenario.n_targets
        self.names = uav_names(n)
        self.family = load_family(scenario.family.name)
        self.family_kernels = FamilyKernels(scenario)
        """The family's compiled observation, reward and step."""
        self._range_d2 = np.array(  # squared range of each entity column (UAVs, radars, targets)
            [squared_range(u.collision_range_m)] * n
            + [squared_range(scenario.radar.detection_range_m)] * r
            + [squared_range(u.surveillance_range_m)] * t)
        self._diagonal = np.arange(n)
        self._scratch = Scratch()
        self._nearest = np.zeros((n_worlds, n))
        """Each UAV's distance to its nearest unfound target after the last state (progress)."""
        self._routes = None
        if scenario.reward.route_distance:
            self._routes = RouteField(scenario.area.size_m, scenario.radar.detection_range_m,
                                      scenario.reward.route_margin_m, n_worlds, t)
            self.worlds.on_reset.append(
                lambda worlds, reset: self._routes.reset(reset, worlds.radar_xy, worlds.target_xy))
        self.info = EngineInfo(
            engine=ENGINE_NAME, scenario=scenario.name, agents=self.names, n_worlds=n_worlds,
            n_radars=r, n_targets=t, dt=scenario.episode.dt,
            max_steps=scenario.episode.max_steps,
            origin=(scenario.origin.lat, scenario.origin.lon, scenario.origin.alt),
            observation=self.family.observation_fields(scenario), v_min=u.v_min, v_max=u.v_max,
            details={
                "area_size_m": scenario.area.size_m, "flight_altitude_m": u.altitude_m,
                "v_initial": u.v_initial, "accel_max": u.accel_max,
                "turn_rate_max_deg": u.turn_rate_max_deg,
                "min_start_distance_m": scenario.target.min_start_distance_m,
                "surveillance_range_m": u.surveillance_range_m,
                "collision_range_m": u.collision_range_m,
                "detection_range_m": scenario.radar.detection_range_m,
                "reward": vars(scenario.reward).copy(),
                "family": {"name": scenario.family.name, **vars(scenario.family.options)},
                "autoreset": "next-step",
            })
        self._compiled = None
        if self.kernel == "numba":
            from sim_server.kernels.step import CompiledStep

            self._compiled = CompiledStep(self)

    def reset(self, seed: int | None) -> StepResult:
        """Reseed and reset all worlds; rewards are 0 and nothing is flagged."""
        w = self.worlds
        w.reset_all(seed)
        k, n = w.pos.shape[:2]
        geometry = self._geometry()
        self._nearest = nearest_unfound(
            self._goal_d2(geometry.d2[:, :, n + self.scenario.radar.count:]), w.found)
        return self._result(np.zeros((k, n), np.float32), np.zeros(k, bool),
                            np.zeros(k, bool), np.ones(k, bool), [], w.velocity_xy(),
                            geometry, self.movement.geodesy(w)())

    def hold_command(self) -> tuple[np.ndarray, np.ndarray]:
        """Current speed and heading of every UAV, as a command."""
        w = self.worlds
        direction = np.zeros((*w.speed.shape, 3))
        direction[..., 0] = np.cos(w.heading)
        direction[..., 1] = np.sin(w.heading)
        return w.speed.copy(), direction

    def step(self, velocity: np.ndarray, direction: np.ndarray) -> StepResult:
        """Fly, sense and reward every live world; reset the worlds that ended last step.

        The trigonometry of the new headings and the relative positions of all entities are
        computed once and shared by the position update, sensing, rewards, observations and
        truth; when no world resets, the per-world masking is skipped (it would be a no-op).
        With the numba kernel, :class:`~sim_server.kernels.step.CompiledStep` steps instead.
        """
        if self._compiled is not None:
            return self._compiled.step(velocity, direction)
        w, s = self.worlds, self.scenario
        resetting, any_reset, happened = self.reset_ended()
        live = ~resetting
        vel = self.movement.move(w, live, any_reset, velocity, direction, s.episode.dt)
        w.episode_step += live
        geodesy = self.movement.geodesy(w)  # overlaps with sensing on large batches

        geometry = self._geometry()
        reward = self._sense_and_reward(live, any_reset, geometry, happened)
        terminated = live & fold(np.logical_and, w.found, 1)
        truncated = live & ~terminated & (w.episode_step >= s.episode.max_steps)
        w.done = terminated | truncated
        happened.extend(events.episode_end(world, terminated[world], w.episode_step[world],
                                           w.found[world].sum(), w.was_detected[world].sum())
                        for world in np.flatnonzero(w.done))
        return self._result(reward, terminated, truncated, resetting, happened, vel, geometry,
                            geodesy())

    def reset_ended(self) -> tuple[np.ndarray, bool, list[Event]]:
        """Start the next episode of every world that ended on the previous step (next-step
        auto-reset): (K,) which worlds reset, whether any did, and their ``reset`` events."""
        w = self.worlds
        resetting = w.done.copy()
        any_reset = bool(resetting.any())
        happened: list[Event] = []
        if any_reset:
            w.episode += resetting
            worlds = np.flatnonzero(resetting)
            w.reset_worlds(worlds)
            happened.extend(events.reset(world, w.episode[world]) for world in worlds)
        return resetting, any_reset, happened

    def _geometry(self) -> Geometry:
        """Relative positions and squared distances of the current state."""
        w = self.worlds
        return relative_geometry(w.pos, w.radar_xy, w.target_xy, self._scratch)

    def _sense_and_reward(self, live: np.ndarray, any_reset: bool, geometry: Geometry,
                          happened: list[Event]) -> np.ndarray:
        """Update arrivals, detections and contacts of live worlds; return the family's rewards.

        Ranges are compared on squared distances against :func:`squared_range` bounds, which
        gives exactly the booleans of comparing the rounded distances; all three ranges are
        compared in one go (one bound per entity column).
        """
        w, s = self.worlds, self.scenario
        n, r = len(self.names), s.radar.count
        within = geometry.d2 <= self._range_d2
        within[:, self._diagonal, self._diagonal] = False  # no UAV is in contact with itself
        if any_reset:
            within &= live[:, None, None]
        d2_target = geometry.d2[:, :, n + r:]
        found_before = w.found.copy() if s.reward.progress_weight else w.found
        arrivals_by_uav = self._arrivals(d2_target, within[:, :, n + r:], happened)
        in_range = within[:, :, n:n + r]
        detected = fold(np.logical_or, in_range, 2)
        fresh = detected & ~w.detected
        if fresh.any():
            happened.extend(events.detection(world, self.names[uav],
                                             np.argmax(in_range[world, uav]))
                            for world, uav in np.argwhere(fresh))
        w.detected = detected
        w.was_detected |= detected

        contacts = np.ascontiguousarray(within[:, :, :n])
        fresh = contacts & ~w.contacts
        if fresh.any():
            happened.extend(events.collision(world, self.names[i], self.names[j])
                            for world, i, j in np.argwhere(np.triu(fresh, 1)))
        w.contacts = contacts
        d2_goal = self._goal_d2(d2_target)
        nearest = nearest_unfound(d2_goal, w.found)
        progress = None
        if s.reward.progress_weight:   # measured to the targets unfound when the step began
            before = (nearest_unfound(d2_goal, found_before) if arrivals_by_uav.any()
                      else nearest)
            progress = self._nearest - before
        self._nearest = nearest
        outside = (outside_area(w.pos, s.area.size_m / 2) if s.reward.boundary_penalty
                   else None)
        near = (radar_proximity(geometry.d2[:, :, n:n + r], s.radar.detection_range_m,
                                s.reward.proximity_margin_m)
                if s.reward.proximity_penalty else None)
        reward = self.family_kernels.reward(nearest, fold(np.logical_or, contacts, 2),
                                            detected, arrivals_by_uav, progress, outside, near)
        return np.where(live[:, None], reward, np.float32(0.0)) if any_reset else reward

    def _goal_d2(self, d2_target: np.ndarray) -> np.ndarray:
        """(K, N, T) squared distances the reward measures to the targets: straight (the
        sensed ``d2_target``) or, with ``[reward] route_distance``, along radar-free routes."""
        if self._routes is None:
            return d2_target
        return np.square(self._routes.distances(self.worlds.pos))

    def _arrivals(self, d2_target: np.ndarray, in_view: np.ndarray,
                  happened: list[Event]) -> np.ndarray:
        """Mark targets newly in view of a UAV (``in_view``: (K, N, T), live worlds only);
        return (K, N) arrivals per UAV.

        Each arrival is credited to the closest UAV (first by index on a tie of the rounded
        distances).
        """
        w = self.worlds
        arrivals_by_uav = np.zeros(w.pos.shape[:2])
        new_found = fold(np.logical_or, in_view, 1) & ~w.found
        if not new_found.any():
            return arrivals_by_uav
        for world, target in np.argwhere(new_found):
            uav = int(np.argmin(np.sqrt(d2_target[world, :, target])))
            arrivals_by_uav[world, uav] += 1
            happened.append(events.arrival(world, self.names[uav], target))
        w.found |= new_found
        w.arrived |= arrivals_by_uav > 0
        return arrivals_by_uav

    def _result(self, reward: np.ndarray, terminated: np.ndarray, truncated: np.ndarray,
                reset: np.ndarray, happened: list[Event], vel: np.ndarray,
                geometry: Geometry, geodesy: UavGeodesy) -> StepResult:
        """Package the current state of all worlds (``vel``, ``geometry``, ``geodesy`` of it)."""
        w = self.worlds
        obs = self.family_kernels.observe(w.pos, vel, w.radar_xy, w.target_xy, w.found,
                                          geometry.d2)
        return StepResult(
            obs=obs, reward=reward, terminated=terminated, truncated=truncated,
            episode=w.episode.copy(), episode_step=w.episode_step.copy(), reset=reset,
            uav=w.uav_truth(vel, geodesy), radar=w.radar_truth,
            target={**w.target_truth, "found": w.found.copy()}, events=happened)

