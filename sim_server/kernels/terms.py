"""Compiled sensing helpers of :func:`~sim_server.kernels.sense.sense`: distances and the
reward terms the engine measures, bit for bit what ``sim_server.sensors`` and
``sim_server.rewards`` compute in numpy.

Squared distances are ``dx * dx + dy * dy`` as ``sensors.relative_geometry`` sums them; roots
are ``sqrt`` (correctly rounded, as ``np.sqrt``). The proximity term's sum over radars is
numpy's pairwise summation, which ``np.sum`` uses along a contiguous axis (sequential below 8
values, eight partial sums up to 128), so the same values come out however many radars.
"""

from __future__ import annotations

import math

import numpy as np

from sim_server.kernels.cache import kernel

PAIRWISE_BLOCK = 128
"""The longest sum :func:`pairwise_sum` reproduces (numpy's block; ``[radar] count`` <= 64)."""


@kernel(inline="always")
def d2(ax: float, ay: float, bx: float, by: float) -> float:
    """Squared distance from (bx, by) to (ax, ay)."""
    dx = ax - bx
    dy = ay - by
    return dx * dx + dy * dy


@kernel(inline="always")
def distances(k: int, pos: np.ndarray, points: np.ndarray, out: np.ndarray) -> None:
    """``out[i, p]``: squared distance from UAV i of world k to ``points[k, p]``."""
    for i in range(pos.shape[1]):
        for q in range(points.shape[1]):
            out[i, q] = d2(points[k, q, 0], points[k, q, 1], pos[k, i, 0], pos[k, i, 1])


@kernel(inline="always")
def nearest_unfound(d2_goal: np.ndarray, i: int, found: np.ndarray, k: int) -> float:
    """Root of the smallest ``d2_goal[i, t]`` over targets t not ``found[k]`` (0 if none is
    left), as ``rewards.nearest_unfound``."""
    best = math.inf
    for t in range(d2_goal.shape[1]):
        if not found[k, t] and d2_goal[i, t] < best:
            best = d2_goal[i, t]
    root = math.sqrt(best)
    return root if math.isfinite(root) else 0.0


@kernel(inline="always")
def pairwise_sum(values: np.ndarray) -> float:
    """``np.sum`` of up to :data:`PAIRWISE_BLOCK` float64 values, in numpy's order."""
    n = values.shape[0]
    if n < 8:
        total = 0.0
        for q in range(n):
            total += values[q]
        return total
    r0, r1, r2, r3 = values[0], values[1], values[2], values[3]
    r4, r5, r6, r7 = values[4], values[5], values[6], values[7]
    q = 8
    while q < n - n % 8:
        r0 += values[q]
        r1 += values[q + 1]
        r2 += values[q + 2]
        r3 += values[q + 3]
        r4 += values[q + 4]
        r5 += values[q + 5]
        r6 += values[q + 6]
        r7 += values[q + 7]
        q += 8
    total = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while q < n:
        total += values[q]
        q += 1
    return total


@kernel(inline="always")
def proximity(d2_radar: np.ndarray, i: int, range_m: float, margin_m: float,
              depth: np.ndarray) -> float:
    """UAV i's depth into the zones of ``margin_m`` beyond the radars' ``range_m``, in
    margins, summed over radars, as ``rewards.radar_proximity`` (``depth``: (R,) work space)."""
    edge = range_m + margin_m
    for r in range(d2_radar.shape[1]):
        value = (edge - math.sqrt(d2_radar[i, r])) / margin_m
        depth[r] = 0.0 if value < 0.0 else value  # np.maximum(value, 0.0); NaN stays NaN
    return pairwise_sum(depth)
