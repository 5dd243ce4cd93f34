"""Compiled observations of the families ``wargame`` and ``wargame_po``, one world at a time.

Each value is what the family's numpy observer writes: the float64 difference (or velocity)
divided by its unit in float64, rounded once to float32; flags are 1.0 or 0.0 (divided by a
unit of 1.0, which changes no bit). The raw float64 values of a world are gathered first and
divided in one plain loop, which the compiler turns into vector divisions (the same IEEE
quotient per element: no reordering, no fastmath). See the families' cards
(``sim_server.families.wargame``, ``wargame_po``) for the layout.
"""

from __future__ import annotations

import numpy as np

from sim_server.kernels.cache import kernel

KM = 1_000.0
"""Metres per kilometre, as ``sim_server.families.wargame.KM``."""

WARGAME = 0
"""Family code of ``wargame`` in :func:`observe_world`."""
WARGAME_PO = 1
"""Family code of ``wargame_po``."""


def units(family: int, n_uavs: int, n_radars: int, n_targets: int, v_max: float) -> np.ndarray:
    """(D,) float64 divisor of each observation column: v_max, KM, or 1.0 for flags."""
    flags = n_radars if family == WARGAME_PO else 0
    return np.array([v_max] * 2 + [KM] * (2 + 2 * (n_uavs - 1) + 2 * n_radars) + [1.0] * flags
                    + [KM] * (2 * n_targets) + [1.0] * n_targets)


@kernel(inline="always")
def _rel(raw: np.ndarray, i: int, at: int, x: float, y: float, own_x: float,
         own_y: float) -> int:
    """Write ``x - own_x, y - own_y`` at ``raw[i, at:at + 2]``; return ``at + 2``."""
    raw[i, at] = x - own_x
    raw[i, at + 1] = y - own_y
    return at + 2


@kernel()
def observe_world(family: int, k: int, pos: np.ndarray, vel: np.ndarray, radar_xy: np.ndarray,
                  target_xy: np.ndarray, found: np.ndarray, seen_d2: float,
                  d2_radar: np.ndarray, unit: np.ndarray, raw: np.ndarray,
                  obs: np.ndarray) -> None:
    """Fill ``obs[k]`` (N, D) for world ``k`` in the layout of ``family`` (a code above).

    ``unit`` is :func:`units`; ``raw`` (N, D) float64 is work space. ``seen_d2`` is
    ``wargame_po``'s squared sensing bound (:func:`~sim_server.sensors.squared_range`),
    compared with ``d2_radar`` (N, R), the squared distances from each UAV to each radar of
    the world; both unused for ``wargame``.
    """
    n_uavs, size = raw.shape
    n_radars = radar_xy.shape[1]
    n_targets = target_xy.shape[1]
    for i in range(n_uavs):
        own_x = pos[k, i, 0]
        own_y = pos[k, i, 1]
        raw[i, 0] = vel[k, i, 0]
        raw[i, 1] = vel[k, i, 1]
        raw[i, 2] = own_x
        raw[i, 3] = own_y
        at = 4
        for j in range(n_uavs):
            if j != i:
                at = _rel(raw, i, at, pos[k, j, 0], pos[k, j, 1], own_x, own_y)
        if family == WARGAME_PO:
            flags = at + 2 * n_radars
            for r in range(n_radars):
                seen = d2_radar[i, r] <= seen_d2
                if seen:
                    _rel(raw, i, at, radar_xy[k, r, 0], radar_xy[k, r, 1], own_x, own_y)
                else:
                    raw[i, at] = 0.0
                    raw[i, at + 1] = 0.0
                raw[i, flags + r] = 1.0 if seen else 0.0
                at += 2
            at = flags + n_radars
        else:
            for r in range(n_radars):
                at = _rel(raw, i, at, radar_xy[k, r, 0], radar_xy[k, r, 1], own_x, own_y)
        for t in range(n_targets):
            at = _rel(raw, i, at, target_xy[k, t, 0], target_xy[k, t, 1], own_x, own_y)
        for t in range(n_targets):
            raw[i, at + t] = 1.0 if found[k, t] else 0.0
    for i in range(n_uavs):
        for q in range(size):
            obs[k, i, q] = raw[i, q] / unit[q]
