"""The observation of every world through the family's compiled ``observe``, and its scaling.

A family's ``observe`` writes one world's raw float64 values (``sim_server.families.contract``);
:func:`scale_into` divides each by its column's unit in float64 and rounds once to float32, in
one plain loop which the compiler turns into vector divisions (the same IEEE quotient per
element: no reordering, no fastmath). :func:`observe_worlds` is the template the numpy kernel's
observation runs (specialised per family, :mod:`sim_server.kernels.specialise`); the compiled
step observes inside :func:`~sim_server.kernels.sense.sense`.
"""

from __future__ import annotations

import numpy as np

from sim_server.families.contract import World
from sim_server.kernels.cache import kernel
from sim_server.kernels.slots import FamilyConstants, family_observe


@kernel(inline="always")
def scale_into(raw: np.ndarray, unit: np.ndarray, obs: np.ndarray, k: int) -> None:
    """``obs[k, i, q] = raw[i, q] / unit[q]``, divided in float64, rounded to ``obs``'s dtype."""
    for i in range(raw.shape[0]):
        for q in range(raw.shape[1]):
            obs[k, i, q] = raw[i, q] / unit[q]


def observe_worlds(pos: np.ndarray, vel: np.ndarray, radar_xy: np.ndarray,
                   target_xy: np.ndarray, found: np.ndarray, d2: np.ndarray,
                   constants: tuple, unit: np.ndarray, obs: np.ndarray) -> None:
    """Template: fill ``obs`` (K, N, D) float32 with the family's observation of every world.

    ``pos`` and ``vel`` are (K, N, 2), ``radar_xy`` (K, R, 2), ``target_xy`` (K, T, 2),
    ``found`` (K, T); ``d2`` (K, N, N + R + T) holds the squared distances from each UAV to
    the UAVs, radars and targets (``sensors.relative_geometry``); ``constants`` is the
    family's ``Constants`` as a plain tuple and ``unit`` the (D,) column divisors.
    """
    k_worlds, n_uavs = pos.shape[0], pos.shape[1]
    n_radars = radar_xy.shape[1]
    c = FamilyConstants(*constants)
    raw = np.full((n_uavs, unit.shape[0]), np.nan)  # a column the family misses stays NaN
    for k in range(k_worlds):
        world = World(pos[k], vel[k], radar_xy[k], target_xy[k], found[k], d2[k, :, :n_uavs],
                      d2[k, :, n_uavs:n_uavs + n_radars], d2[k, :, n_uavs + n_radars:])
        family_observe(world, c, raw)
        scale_into(raw, unit, obs, k)
