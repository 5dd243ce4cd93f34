"""Sensing in batched worlds: who sees what, from horizontal distances.

All functions take (K, A, 2) and (K, B, 2) positions in metres and return (K, A, B) arrays.
UAVs fly at one altitude and radars and targets sit on the ground, so ranges are horizontal
(a radar's detection volume is a vertical cylinder; the paper is 2-D as well).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np


def pairwise_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(K, A, B) horizontal distances between every a and every b."""
    diff = a[:, :, None, :] - b[:, None, :, :]
    return np.sqrt(np.einsum("...i,...i->...", diff, diff))


def squared_range(distance: float) -> float:
    """The largest ``x`` with ``sqrt(x) <= distance``, so ``d2 <= it`` iff ``sqrt(d2) <= distance``.

    ``np.sqrt`` is correctly rounded and monotone, so comparing squared distances with this
    bound gives exactly the booleans that comparing rounded distances with ``distance`` gives,
    without taking a square root per pair.
    """
    if not distance >= 0:
        return -math.inf  # no distance is within a negative or NaN range
    if math.isinf(distance):
        return math.inf
    x = distance * distance
    while math.sqrt(x) > distance:
        x = math.nextafter(x, -math.inf)
    while math.sqrt(nxt := math.nextafter(x, math.inf)) <= distance:
        x = nxt
    return x


class Geometry(NamedTuple):
    """Where every entity of every world is, seen from every UAV of that world.

    Entity columns are the N UAVs, then the R radars, then the T targets.
    """

    rel: np.ndarray
    """(K, N, N + R + T, 2) float64: entity position minus UAV position, metres."""
    d2: np.ndarray
    """(K, N, N + R + T) float64: squared horizontal distances (bitwise equal to the squares
    :func:`pairwise_distance` takes the root of)."""


def relative_geometry(pos: np.ndarray, radar_xy: np.ndarray, target_xy: np.ndarray) -> Geometry:
    """Relative positions and squared distances of UAVs (K,N,2), radars and targets, in one go.

    Positions are viewed as complex numbers so that one broadcast subtraction, whose inner
    loop runs over entities instead of over the two coordinates, gives every difference;
    complex subtraction is the two real subtractions, so the values are unchanged.
    """
    k, n, _ = pos.shape
    points = np.concatenate((pos, radar_xy, target_xy), axis=1)
    as_complex = points.view(np.complex128)[..., 0]
    rel = (as_complex[:, None, :] - as_complex[:, :n, None]).view(np.float64)
    rel = rel.reshape(k, n, -1, 2)
    square = rel * rel
    return Geometry(rel, square[..., 0] + square[..., 1])


def uav_contacts(pos: np.ndarray, collision_range: float) -> np.ndarray:
    """(K, N, N) bool: UAV pairs within ``collision_range`` (diagonal False)."""
    d = pairwise_distance(pos, pos)
    n = pos.shape[1]
    d[:, np.arange(n), np.arange(n)] = np.inf
    return d <= collision_range
