"""Per-UAV reward: the paper's equations (2)-(3) with the sign made explicit, plus penalties.

    r_i = - min_{j unfound} D(i, j) / distance_scale      (closer is better; 0 once all found)
          - collision_penalty * [i collides]              (the paper's C = -1)
          - detection_penalty * [i inside a radar range]  (ours: the paper only says "bypass")
          + arrival_bonus * (targets i found this step)   (ours: makes arrivals worth it)

Differences from the paper: it writes R_i = min_j D(i, j) + C with no sign and over all
targets; we negate the distance (so that closer is better, as its text says) and take the
minimum over targets not yet found, so that a UAV moves on after an arrival instead of
circling a found target. The detection penalty and arrival bonus are configurable (0 turns
them off). Each UAV's reward depends only on the state, never on the order agents are read.
"""

from __future__ import annotations

import numpy as np

from sim_server.config import RewardConfig
from sim_server.sensors import fold


def nearest_unfound(uav_target_d2: np.ndarray, found: np.ndarray) -> np.ndarray:
    """(K, N) distance, m, from each UAV to its nearest unfound target (0 when none is left).

    Takes squared distances (K, N, T): the square root of the smallest square is the smallest
    root (``np.sqrt`` is monotone and correctly rounded), so this equals the minimum taken by
    a minimum taken over rounded distances, with one root per UAV instead of per pair.
    """
    k, n, t = uav_target_d2.shape
    if not t:
        return np.zeros((k, n))
    masked = np.where(found[:, None, :], np.inf, uav_target_d2) if found.any() else uav_target_d2
    nearest = np.sqrt(fold(np.minimum, masked, 2))
    return np.where(np.isfinite(nearest), nearest, 0.0)


def combine_rewards(cfg: RewardConfig, nearest: np.ndarray, colliding: np.ndarray,
                    detected: np.ndarray, arrivals_by_uav: np.ndarray,
                    progress: np.ndarray | float = 0.0,
                    outside: np.ndarray | float = 0.0) -> np.ndarray:
    """(K, N) float32 rewards from the nearest-unfound-target distance and per-UAV terms.

    ``progress`` is the step's decrease, m, of each UAV's distance to its nearest target among
    those unfound when the step began (the same targets before and after, so finding one is
    not a sudden loss of progress): the difference of the potential ``-nearest``
    (potential-based shaping, Ng et al. 1999, with the discount left out). ``outside`` flags
    UAVs outside the mission area. Both only count when their weights are not 0.
    """
    reward = (-nearest / cfg.distance_scale_m
              - cfg.collision_penalty * colliding
              - cfg.detection_penalty * detected
              + cfg.arrival_bonus * arrivals_by_uav)
    if cfg.progress_weight:
        reward = reward + cfg.progress_weight * progress / cfg.distance_scale_m
    if cfg.boundary_penalty:
        reward = reward - cfg.boundary_penalty * outside
    return reward.astype(np.float32)


def outside_area(pos: np.ndarray, half_size_m: float) -> np.ndarray:
    """(K, N) bool: the UAV's east or north coordinate lies beyond ``half_size_m`` of the origin."""
    return np.abs(pos).max(axis=-1) > half_size_m
