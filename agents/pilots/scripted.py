"""Scripted policies: baselines that need no training, built only from observations.

``GreedyPolicy`` flies every UAV straight at its nearest target not yet found, at full speed.
It ignores radars and the other UAVs on purpose: it is the floor a learned policy must beat,
and the stand-in for one until a trained checkpoint is shipped.
"""

from __future__ import annotations

import numpy as np

from acs_bridge.engine import EngineInfo
from agents.pilots.obs_view import ObservationView


class GreedyPolicy:
    """Nearest unfound target, full speed; holds heading when every target is found."""

    NEEDS = ("self_vel", "target_rel", "target_found")
    """Observation fields the policy reads."""

    def __init__(self, info: EngineInfo) -> None:
        self.view = ObservationView(info)
        missing = [name for name in self.NEEDS if name not in self.view.slices]
        if missing:
            raise ValueError(f"the greedy policy needs observation fields {list(self.NEEDS)}; "
                             f"engine {info.engine!r} ({info.scenario}) has no {missing}: "
                             "fly a trained checkpoint instead (acs-agent CHECKPOINT)")
        self.v_max = info.v_max

    def act(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(K, N, D) observations -> (K, N) speeds and (K, N, 3) ENU directions."""
        rel = self.view.pairs(obs, "target_rel")                 # (K, N, T, 2) km
        found = self.view.get(obs, "target_found") > 0.5         # (K, N, T)
        dist = np.where(found, np.inf, np.hypot(rel[..., 0], rel[..., 1]))
        nearest = np.argmin(dist, axis=-1)                        # (K, N)
        heading = np.take_along_axis(rel, nearest[..., None, None], axis=-2)[..., 0, :]
        own_velocity = self.view.get(obs, "self_vel")            # (K, N, 2)
        all_found = np.isinf(dist).all(axis=-1)
        heading = np.where(all_found[..., None], own_velocity, heading)
        stuck = np.hypot(heading[..., 0], heading[..., 1]) < 1e-9
        heading = np.where(stuck[..., None], np.array([1.0, 0.0]), heading)
        direction = np.zeros((*heading.shape[:-1], 3))
        direction[..., :2] = heading
        return np.full(heading.shape[:-1], self.v_max), direction
