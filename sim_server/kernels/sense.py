"""Compiled sensing, reward, episode ends, status bits and observation of every world.

One loop over worlds does what ``AcsEngine._sense_and_reward`` and the end of
``AcsEngine.step`` do in numpy: arrivals (credited to the closest UAV, first by index on a tie
of the rounded distances), detections, contacts, the reward terms
(:mod:`sim_server.kernels.terms`), the terminated/truncated flags, the UAV status bits, and the
family's reward and observation, by the family's own compiled ``reward`` and ``observe``.
:func:`sense` is a template, compiled once per family
(:func:`~sim_server.kernels.specialise.specialise`). Ranges are compared on squared distances
against :func:`~sim_server.sensors.squared_range` bounds, as the reference does. New events are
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
from sim_server.families.contract import RewardTerms, World
from sim_server.kernels.cache import kernel
from sim_server.kernels.observe import scale_into
from sim_server.kernels.slots import FamilyConstants, family_observe, family_reward
from sim_server.kernels.terms import distances, nearest_unfound, proximity
from sim_server.rewards import RewardWeights

RANGES = ("collision", "detection", "surveillance")
"""What ``ranges`` holds, in this order: the squared bounds of these ranges."""


@kernel(inline="always")
def credit_arrivals(k: int, found: np.ndarray, d2_target: np.ndarray, surv_d2: float,
                    credited: np.ndarray, arrivals: np.ndarray, n_arr: int) -> int:
    """Mark world k's unfound targets within ``surv_d2`` of a UAV found, credit each to the
    closest UAV (first on a tie of the rounded distances) in ``credited``, log them in
    ``arrivals`` from row ``n_arr`` on; return the new row count."""
    n_uavs = d2_target.shape[0]
    for t in range(d2_target.shape[1]):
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
    return n_arr


def sense(resetting: np.ndarray, pos: np.ndarray, vel: np.ndarray,
          radar_xy: np.ndarray, target_xy: np.ndarray, goal_d2: np.ndarray, use_goal: bool,
          ranges: np.ndarray, detection_m: float, weights: tuple, constants: tuple,
          half_size: float, max_steps: int, unit: np.ndarray,
          found: np.ndarray, detected: np.ndarray, was_detected: np.ndarray,
          arrived: np.ndarray, contacts: np.ndarray, episode_step: np.ndarray,
          nearest: np.ndarray, done: np.ndarray,
          reward: np.ndarray, terminated: np.ndarray, truncated: np.ndarray,
          status: np.ndarray, vel_enu: np.ndarray, obs: np.ndarray,
          arrivals: np.ndarray, detections: np.ndarray, collisions: np.ndarray,
          ) -> tuple[int, int, int]:
    """Template: sense, reward and observe the state after a move; return the event counts.

    Updates the flags ``found`` .. ``contacts`` (live worlds), ``episode_step`` (+1 where
    live), ``nearest`` (every world: the distance the next step's progress starts from) and
    ``done``; writes the step's ``reward`` .. ``obs`` (``unit``: the family's observation
    units). ``ranges`` holds the squared bounds of :data:`RANGES`, ``detection_m`` the radars'
    range itself (for the proximity term); ``weights`` is a
    :data:`~sim_server.rewards.RewardWeights` and ``constants`` the family's ``Constants``, as
    plain tuples. ``goal_d2`` (K, N, T) replaces the straight squared distances to targets in
    the reward terms when ``use_goal``.
    """
    k_worlds, n_uavs = pos.shape[0], pos.shape[1]
    n_radars, n_targets = radar_xy.shape[1], target_xy.shape[1]
    col_d2, det_d2, surv_d2 = ranges[0], ranges[1], ranges[2]
    w = RewardWeights(*weights)
    c = FamilyConstants(*constants)
    n_arr = 0
    n_det = 0
    n_col = 0
    credited = np.zeros(n_uavs)
    before = np.zeros(n_uavs)
    near_radars = np.zeros(n_uavs)
    d2_uav = np.empty((n_uavs, n_uavs))
    d2_radar = np.empty((n_uavs, n_radars))
    d2_target = np.empty((n_uavs, n_targets))
    d2_goal = np.empty((n_uavs, n_targets))
    raw = np.full((n_uavs, unit.shape[0]), np.nan)  # a column the family misses stays NaN
    for k in range(k_worlds):
        live = not resetting[k]
        if live:
            episode_step[k] += 1
        distances(k, pos, pos, d2_uav)
        distances(k, pos, radar_xy, d2_radar)
        distances(k, pos, target_xy, d2_target)
        goal = d2_target
        if use_goal:
            goal = d2_goal
            for i in range(n_uavs):
                for t in range(n_targets):
                    goal[i, t] = goal_d2[k, i, t]
        if w.progress_weight != 0.0:  # measured to the targets unfound when the step began
            for i in range(n_uavs):
                before[i] = nearest_unfound(goal, i, found, k)
        if w.proximity_penalty != 0.0:  # out of the loop below, which it would slow down
            for i in range(n_uavs):
                near_radars[i] = proximity(d2_radar, i, detection_m, w.proximity_margin_m)
        credited[:] = 0.0
        if live:
            n_arr = credit_arrivals(k, found, d2_target, surv_d2, credited, arrivals, n_arr)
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
            near = nearest_unfound(goal, i, found, k)
            progress = nearest[k, i] - before[i] if w.progress_weight != 0.0 else 0.0
            outside = w.boundary_penalty != 0.0 and (abs(pos[k, i, 0]) > half_size
                                                      or abs(pos[k, i, 1]) > half_size)
            value = family_reward(w, c, RewardTerms(near, colliding, det, credited[i],
                                                    progress, outside, near_radars[i]))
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
        family_observe(World(pos[k], vel[k], radar_xy[k], target_xy[k], found[k], d2_uav,
                             d2_radar, d2_target), c, raw)
        scale_into(raw, unit, obs, k)
    return n_arr, n_det, n_col
