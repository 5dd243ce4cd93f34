"""Sensing in batched worlds: who sees what, from horizontal distances.

All functions take (K, A, 2) and (K, B, 2) positions in metres and return (K, A, B) arrays.
UAVs fly at one altitude and radars and targets sit on the ground, so ranges are horizontal
(a radar's detection volume is a vertical cylinder; the paper is 2-D as well).
"""

from __future__ import annotations

import numpy as np


def pairwise_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(K, A, B) horizontal distances between every a and every b."""
    diff = a[:, :, None, :] - b[:, None, :, :]
    return np.sqrt(np.einsum("...i,...i->...", diff, diff))


def uav_contacts(pos: np.ndarray, collision_range: float) -> np.ndarray:
    """(K, N, N) bool: UAV pairs closer than ``collision_range`` (diagonal False)."""
    d = pairwise_distance(pos, pos)
    n = pos.shape[1]
    d[:, np.arange(n), np.arange(n)] = np.inf
    return d < collision_range
