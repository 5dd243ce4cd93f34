"""The built-in ACS-like engine: K batched worlds of UAVs, radars and targets.

One step, for every world not being reset: fly (flight model), sense (arrivals, detections,
collisions), reward, and decide termination (every target found) or truncation (step limit).
A world whose episode ended on the previous step is reset instead (next-step auto-reset).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from acs_bridge.engine import Engine, EngineInfo, StepResult
from sim_server.config import Scenario
from sim_server.dynamics import FlightModel, KinematicFlight
from sim_server.geodesy import LocalFrame
from sim_server.observation import ObservationBuilder, observation_fields
from sim_server.rewards import compute_rewards
from sim_server.sensors import pairwise_distance, uav_contacts
from sim_server.world import BatchedWorlds

ENGINE_NAME = "acs-like"


def uav_names(n: int) -> tuple[str, ...]:
    """The UAV ids of a scenario with ``n`` UAVs."""
    return tuple(f"uav_{i}" for i in range(n))


class AcsEngine(Engine):
    """The ACS-like engine over ``n_worlds`` copies of one scenario."""

    def __init__(self, scenario: Scenario, n_worlds: int = 1,
                 flight: FlightModel | None = None) -> None:
        if n_worlds < 1:
            raise ValueError(f"n_worlds must be at least 1, got {n_worlds}")
        u = scenario.uav
        self.scenario = scenario
        self.flight = flight or KinematicFlight(u.v_min, u.v_max, u.accel_max,
                                                np.radians(u.turn_rate_max_deg))
        self.frame = LocalFrame(scenario.origin.lat, scenario.origin.lon, scenario.origin.alt)
        self.worlds = BatchedWorlds(scenario, n_worlds, self.frame)
        n, r, t = u.count, scenario.radar.count, scenario.n_targets
        self.names = uav_names(n)
        self.observer = ObservationBuilder(n, r, t, u.v_max)
        self.info = EngineInfo(
            engine=ENGINE_NAME, scenario=scenario.name, agents=self.names, n_worlds=n_worlds,
            n_radars=r, n_targets=t, dt=scenario.episode.dt,
            max_steps=scenario.episode.max_steps,
            origin=(scenario.origin.lat, scenario.origin.lon, scenario.origin.alt),
            observation=observation_fields(n, r, t), v_min=u.v_min, v_max=u.v_max,
            details={
                "area_size_m": scenario.area.size_m, "flight_altitude_m": u.altitude_m,
                "accel_max": u.accel_max, "turn_rate_max_deg": u.turn_rate_max_deg,
                "surveillance_range_m": u.surveillance_range_m,
                "collision_range_m": u.collision_range_m,
                "detection_range_m": scenario.radar.detection_range_m,
                "reward": vars(scenario.reward).copy(),
                "autoreset": "next-step",
            })

    def reset(self, seed: int | None) -> StepResult:
        """Reseed and reset all worlds; rewards are 0 and nothing is flagged."""
        w = self.worlds
        w.reset_all(seed)
        k, n = w.pos.shape[:2]
        return self._result(np.zeros((k, n), np.float32), np.zeros(k, bool),
                            np.zeros(k, bool), np.ones(k, bool), [])

    def hold_command(self) -> tuple[np.ndarray, np.ndarray]:
        """Current speed and heading of every UAV, as a command."""
        w = self.worlds
        direction = np.zeros((*w.speed.shape, 3))
        direction[..., 0] = np.cos(w.heading)
        direction[..., 1] = np.sin(w.heading)
        return w.speed.copy(), direction

    def step(self, velocity: np.ndarray, direction: np.ndarray) -> StepResult:
        """Fly, sense and reward every live world; reset the worlds that ended last step."""
        w, s = self.worlds, self.scenario
        resetting = w.done.copy()
        events: list[dict[str, Any]] = []
        w.episode += resetting
        w.reset_worlds(np.flatnonzero(resetting))
        for world in np.flatnonzero(resetting):
            events.append({"world": int(world), "kind": "reset", "episode": int(w.episode[world])})
        live = ~resetting
        speed, heading = self.flight.step(w.speed, w.heading, velocity, direction,
                                          s.episode.dt)
        w.speed = np.where(live[:, None], speed, w.speed)
        w.heading = np.where(live[:, None], heading, w.heading)
        w.pos = w.pos + live[:, None, None] * w.velocity_xy() * s.episode.dt
        w.episode_step += live

        reward, events_of_step = self._sense_and_reward(live)
        events.extend(events_of_step)
        terminated = live & w.found.all(axis=1)
        truncated = live & ~terminated & (w.episode_step >= s.episode.max_steps)
        w.done = terminated | truncated
        for world in np.flatnonzero(w.done):
            events.append({"world": int(world), "kind": "episode_end",
                           "reason": "terminated" if terminated[world] else "truncated",
                           "steps": int(w.episode_step[world]),
                           "arrivals": int(w.found[world].sum()),
                           "detected_uavs": int(w.was_detected[world].sum())})
        return self._result(reward, terminated, truncated, resetting, events)

    def _sense_and_reward(self, live: np.ndarray) -> tuple[np.ndarray, list[dict[str, Any]]]:
        """Update arrivals, detections and contacts of live worlds; return rewards and events."""
        w, s = self.worlds, self.scenario
        events: list[dict[str, Any]] = []
        d_target = pairwise_distance(w.pos, w.target_xy)
        in_view = d_target <= s.uav.surveillance_range_m
        new_found = in_view.any(axis=1) & ~w.found & live[:, None]
        finder = np.argmin(d_target, axis=1)  # the closest UAV is credited
        arrivals_by_uav = np.zeros(w.pos.shape[:2])
        for world, target in np.argwhere(new_found):
            uav = finder[world, target]
            arrivals_by_uav[world, uav] += 1
            events.append({"world": int(world), "kind": "arrival", "uav": self.names[uav],
                           "target": int(target)})
        w.found |= new_found
        w.arrived |= arrivals_by_uav > 0

        in_range = pairwise_distance(w.pos, w.radar_xy) <= s.radar.detection_range_m
        detected = in_range.any(axis=2) & live[:, None]
        for world, uav in np.argwhere(detected & ~w.detected):
            events.append({"world": int(world), "kind": "detection", "uav": self.names[uav],
                           "radar": int(np.argmax(in_range[world, uav]))})
        w.detected = detected
        w.was_detected |= detected

        contacts = uav_contacts(w.pos, s.uav.collision_range_m) & live[:, None, None]
        for world, i, j in np.argwhere(np.triu(contacts & ~w.contacts, 1)):
            events.append({"world": int(world), "kind": "collision", "uav": self.names[i],
                           "other": self.names[j]})
        w.contacts = contacts
        reward = compute_rewards(s.reward, d_target, w.found, contacts.any(axis=2), detected,
                                 arrivals_by_uav)
        return np.where(live[:, None], reward, np.float32(0.0)), events

    def _result(self, reward: np.ndarray, terminated: np.ndarray, truncated: np.ndarray,
                reset: np.ndarray, events: list[dict[str, Any]]) -> StepResult:
        """Package the current state of all worlds."""
        w = self.worlds
        obs = self.observer.build(w.pos, w.velocity_xy(), w.radar_xy, w.target_xy, w.found)
        return StepResult(
            obs=obs, reward=reward, terminated=terminated, truncated=truncated,
            episode=w.episode.copy(), episode_step=w.episode_step.copy(), reset=reset,
            uav=w.uav_truth(), radar=w.radar_truth,
            target={**w.target_truth, "found": w.found.copy()}, events=events)
