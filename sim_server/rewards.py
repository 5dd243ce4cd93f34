"""Reward terms the engine measures on every step, and the ``[reward]`` numbers by name.

The formula lives with the scenario family (``sim_server.families``; the wargame's is in
:mod:`sim_server.families.wargame`): the engine senses, and these helpers compute, the
distance to the nearest unfound target, whether a UAV is outside the mission area and how
close it is to the radars; contacts, detections and arrivals come from the engine's sensing.
Each term depends only on the state, never on the order UAVs are read. The compiled kernels
compute the same terms (:mod:`sim_server.kernels.terms`); a family's reward reads the
scenario's weights as a :data:`RewardWeights`.
"""

from __future__ import annotations

import dataclasses
import typing

import numpy as np

from sim_server.config import RewardConfig
from sim_server.sensors import fold

RewardWeights = typing.NamedTuple(  # type: ignore[misc]
    "RewardWeights", [(f.name, float) for f in dataclasses.fields(RewardConfig)
                      if typing.get_type_hints(RewardConfig)[f.name] is float])
RewardWeights.__doc__ = """Every number of ``[reward]`` (the float fields of
:class:`~sim_server.config.RewardConfig`, documented there) by name: what a family's
``reward`` reads, as ``weights.collision_penalty``. Derived from the dataclass, so a new
``[reward]`` key is here without another edit."""


def reward_weights(config: RewardConfig) -> RewardWeights:
    """The :data:`RewardWeights` of a scenario's ``[reward]`` table."""
    return RewardWeights(*(float(getattr(config, name)) for name in RewardWeights._fields))


def nearest_unfound(uav_target_d2: np.ndarray, found: np.ndarray) -> np.ndarray:
    """(K, N) distance, m, from each UAV to its nearest unfound target (0 when none is left).

    Takes squared distances (K, N, T): the square root of the smallest square is the smallest
    root (``np.sqrt`` is monotone and correctly rounded), so this equals the minimum taken
    over rounded distances, with one root per UAV instead of per pair.
    """
    k, n, t = uav_target_d2.shape
    if not t:
        return np.zeros((k, n))
    masked = np.where(found[:, None, :], np.inf, uav_target_d2) if found.any() else uav_target_d2
    nearest = np.sqrt(fold(np.minimum, masked, 2))
    return np.where(np.isfinite(nearest), nearest, 0.0)


def outside_area(pos: np.ndarray, half_size_m: float) -> np.ndarray:
    """(K, N) bool: the UAV's east or north coordinate lies beyond ``half_size_m`` of the origin."""
    return np.abs(pos).max(axis=-1) > half_size_m


def radar_proximity(uav_radar_d2: np.ndarray, range_m: float, margin_m: float) -> np.ndarray:
    """(K, N) how deep each UAV is into the zones of ``margin_m`` beyond the radars' range,
    in margins, summed over radars: 0 at ``range_m + margin_m`` or farther, 1 at the range,
    more inside it. Takes squared distances (K, N, R)."""
    depth = (range_m + margin_m - np.sqrt(uav_radar_d2)) / margin_m
    return np.maximum(depth, 0.0).sum(axis=-1)
