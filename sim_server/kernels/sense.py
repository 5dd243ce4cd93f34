"""Compiled sensing, reward, episode ends, status bits and observation of every world.

One loop over worlds does what ``AcsEngine._sense_and_reward`` and the end of
``AcsEngine.step`` do in numpy: arrivals (credited to the closest UAV, first by index on a tie
of the rounded distances), detections, contacts, the reward terms and the wargame reward, the
terminated/truncated flags, the UAV status bits and the observation
(:func:`~sim_server.kernels.observe.observe_world`). Ranges are compared on squared distances
``dx * dx + dy * dy`` against :func:`~sim_server.sensors.squared_range` bounds, as the
reference does; square roots are ``sqrt`` (correctly rounded, as ``np.sqrt``). New events are
written to three (M, 3) int64 buffers, world-major as ``np.argwhere`` lists them, and counted.
"""

from __future__ import annotations

import math

import numpy as np

from acs_bridge.engine import (
    STATUS_ARRIVED,
    STATUS_COLLIDING,
    STATUS_DETECTED,
    STATUS_WAS_DETECTED,
)
from sim_server.kernels.cache import kernel
from sim_server.kernels.observe import observe_world

RANGES = 3
"""``ranges`` holds the squared collision, detection and surveillance bounds, in this order."""
WEIGHTS = 6
"""``weights``: distance scale, collision, detection, arrival, progress, boundary weights."""


@kernel(inline="always")
def _d2(ax: float, ay: float, bx: float, by: float) -> float:
    """Squared distance from (bx, by) to (ax, ay), as ``sensors.relative_geometry`` sums it."""
    dx = ax - bx
    dy = ay - by
    return dx * dx + dy * dy


@kernel(inline="always")
def _distances(k: int, pos: np.ndarray, points: np.ndarray, out: np.ndarray) -> None:
    """``out[i, p]``: squared distance from UAV i of world k to ``points[k, p]``."""
    for i in range(pos.shape[1]):
        for q in range(points.shape[1]):
            out[i, q] = _d2(points[k, q, 0], points[k, q, 1], pos[k, i, 0], pos[k, i, 1])


@kernel(inline="always")
def _nearest(d2: np.ndarray, i: int, found: np.ndarray, k: int) -> float:
    """Root of the smallest ``d2[i, t]`` over targets t not ``found[k]`` (0 if none left)."""
    best = math.inf
    for t in range(d2.shape[1]):
        if not found[k, t] and d2[i, t] < best:
            best = d2[i, t]
    root = math.sqrt(best)
    return root if math.isfinite(root) else 0.0


@kernel()
def sense(family: int, resetting: np.ndarray, pos: np.ndarray, vel: np.ndarray,
          radar_xy: np.ndarray, target_xy: np.ndarray, goal_d2: np.ndarray, use_goal: bool,
          ranges: np.ndarray, weights: np.ndarray, half_size: float, max_steps: int,
          seen_d2: float, unit: np.ndarray,
          found: np.ndarray, detected: np.ndarray, was_detected: np.ndarray,
          arrived: np.ndarray, contacts: np.ndarray, episode_step: np.ndarray,
          nearest: np.ndarray, done: np.ndarray,
          reward: np.ndarray, terminated: np.ndarray, truncated: np.ndarray,
          status: np.ndarray, vel_enu: np.ndarray, obs: np.ndarray,
          arrivals: np.ndarray, detections: np.ndarray, collisions: np.ndarray,
          ) -> tuple[int, int, int]:
    """Sense, reward and observe the state after a move; return the three event counts.

    Updates the flags ``found`` .. ``contacts`` (live worlds), ``episode_step`` (+1 where
    live), ``nearest`` (every world: the distance the next step's progress starts from) and
    ``done``; writes the step's ``reward`` .. ``obs`` (``unit``: the observation's
    :func:`~sim_server.kernels.observe.units`). ``goal_d2`` (K, N, T) replaces the
    straight squared distances to targets in the reward terms when ``use_goal``.
    """
    k_worlds, n_uavs = pos.shape[0], pos.shape[1]
    n_radars, n_targets = radar_xy.shape[1], target_xy.shape[1]
    col_d2, det_d2, surv_d2 = ranges[0], ranges[1], ranges[2]
    scale, w_collision, w_detection, w_arrival, w_progress, w_boundary = (
        weights[0], weights[1], weights[2], weights[3], weights[4], weights[5])
    n_arr = 0
    n_det = 0
    n_col = 0
    credited = np.zeros(n_uavs)
    before = np.zeros(n_uavs)
    d2_uav = np.empty((n_uavs, n_uavs))
    d2_radar = np.empty((n_uavs, n_radars))
    d2_target = np.empty((n_uavs, n_targets))
    d2_goal = np.empty((n_uavs, n_targets))
    raw = np.empty((n_uavs, unit.shape[0]))
    for k in range(k_worlds):
        live = not resetting[k]
        if live:
            episode_step[k] += 1
        _distances(k, pos, pos, d2_uav)
        _distances(k, pos, radar_xy, d2_radar)
        _distances(k, pos, target_xy, d2_target)
        goal = d2_target
        if use_goal:
            goal = d2_goal
            for i in range(n_uavs):
                for t in range(n_targets):
                    goal[i, t] = goal_d2[k, i, t]
        if w_progress != 0.0:  # measured to the targets unfound when the step began
            for i in range(n_uavs):
                before[i] = _nearest(goal, i, found, k)
        credited[:] = 0.0
        if live:
            for t in range(n_targets):
                if found[k, t]:
                    continue
                in_view = False
                for i in range(n_uavs):
                    if d2_target[i, t] <= surv_d2:
                        in_view = True
                        break
                if not in_view:
                    continue
                best = 0
                best_d = math.sqrt(d2_target[0, t])
                for i in range(1, n_uavs):
                    d = math.sqrt(d2_target[i, t])
                    if d < best_d:
                        best, best_d = i, d
                credited[best] += 1.0
                found[k, t] = True
                arrivals[n_arr, 0], arrivals[n_arr, 1], arrivals[n_arr, 2] = k, best, t
                n_arr += 1
        all_found = True
        for t in range(n_targets):
            all_found = all_found and found[k, t]
        for i in range(n_uavs):
            det = False
            first = 0
            if live:
                for r in range(n_radars):
                    if d2_radar[i, r] <= det_d2:
                        det, first = True, r
                        break
            if det and not detected[k, i]:
                detections[n_det, 0], detections[n_det, 1], detections[n_det, 2] = k, i, first
                n_det += 1
            detected[k, i] = det
            was_detected[k, i] = was_detected[k, i] or det
            if credited[i] > 0.0:
                arrived[k, i] = True
            colliding = False
            for j in range(n_uavs):
                touch = live and j != i and d2_uav[i, j] <= col_d2
                if touch and j > i and not contacts[k, i, j]:
                    collisions[n_col, 0], collisions[n_col, 1], collisions[n_col, 2] = k, i, j
                    n_col += 1
                contacts[k, i, j] = touch
                colliding = colliding or touch
            near = _nearest(goal, i, found, k)
            value = ((-near) / scale - w_collision * (1.0 if colliding else 0.0)
                     - w_detection * (1.0 if det else 0.0) + w_arrival * credited[i])
            if w_progress != 0.0:
                progress = nearest[k, i] - before[i]
                value = value + w_progress * progress / scale
            if w_boundary != 0.0:
                outside = abs(pos[k, i, 0]) > half_size or abs(pos[k, i, 1]) > half_size
                value = value - w_boundary * (1.0 if outside else 0.0)
            nearest[k, i] = near
            reward[k, i] = value if live else 0.0
            status[k, i] = ((STATUS_DETECTED if det else 0)
                            | (STATUS_COLLIDING if colliding else 0)
                            | (STATUS_WAS_DETECTED if was_detected[k, i] else 0)
                            | (STATUS_ARRIVED if arrived[k, i] else 0))
            vel_enu[k, i, 0] = vel[k, i, 0]
            vel_enu[k, i, 1] = vel[k, i, 1]
            vel_enu[k, i, 2] = 0.0
        terminated[k] = live and all_found
        truncated[k] = live and not all_found and episode_step[k] >= max_steps
        done[k] = terminated[k] or truncated[k]
        observe_world(family, k, pos, vel, radar_xy, target_xy, found, seen_d2, d2_radar,
                      unit, raw, obs)
    return n_arr, n_det, n_col
