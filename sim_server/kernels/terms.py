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
"""The longest sum :func:`proximity` reproduces (numpy's block; ``[radar] count`` <= 64)."""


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
def depth(d2_radar: np.ndarray, i: int, r: int, edge: float, margin_m: float) -> float:
    """UAV i's depth into radar r's zone, in margins: ``max((edge - d) / margin_m, 0)``
    (``np.maximum``'s result: a NaN would stay NaN)."""
    value = (edge - math.sqrt(d2_radar[i, r])) / margin_m
    return 0.0 if value < 0.0 else value


@kernel(inline="always")
def proximity(d2_radar: np.ndarray, i: int, range_m: float, margin_m: float) -> float:
    """UAV i's depth into the zones of ``margin_m`` beyond the radars' ``range_m``, in
    margins, summed over the radars in ``np.sum``'s order (see the module docstring), as
    ``rewards.radar_proximity``; at most :data:`PAIRWISE_BLOCK` radars."""
    edge = range_m + margin_m
    n = d2_radar.shape[1]
    if n < 8:
        total = 0.0
        for r in range(n):
            total += depth(d2_radar, i, r, edge, margin_m)
        return total
    p0, p1 = depth(d2_radar, i, 0, edge, margin_m), depth(d2_radar, i, 1, edge, margin_m)
    p2, p3 = depth(d2_radar, i, 2, edge, margin_m), depth(d2_radar, i, 3, edge, margin_m)
    p4, p5 = depth(d2_radar, i, 4, edge, margin_m), depth(d2_radar, i, 5, edge, margin_m)
    p6, p7 = depth(d2_radar, i, 6, edge, margin_m), depth(d2_radar, i, 7, edge, margin_m)
    r = 8
    while r < n - n % 8:
        p0 += depth(d2_radar, i, r, edge, margin_m)
        p1 += depth(d2_radar, i, r + 1, edge, margin_m)
        p2 += depth(d2_radar, i, r + 2, edge, margin_m)
        p3 += depth(d2_radar, i, r + 3, edge, margin_m)
        p4 += depth(d2_radar, i, r + 4, edge, margin_m)
        p5 += depth(d2_radar, i, r + 5, edge, margin_m)
        p6 += depth(d2_radar, i, r + 6, edge, margin_m)
        p7 += depth(d2_radar, i, r + 7, edge, margin_m)
        r += 8
    total = ((p0 + p1) + (p2 + p3)) + ((p4 + p5) + (p6 + p7))
    while r < n:
        total += depth(d2_radar, i, r, edge, margin_m)
        r += 1
    return total
