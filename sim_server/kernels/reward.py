"""The reward of every UAV through the family's compiled ``reward``, for the numpy kernel.

:func:`reward_worlds` is the template (specialised per family,
:mod:`sim_server.kernels.specialise`) that the numpy kernel calls with the reward terms it
sensed; the compiled step calls the family's ``reward`` inside
:func:`~sim_server.kernels.sense.sense`. Either way one UAV's
:class:`~sim_server.families.contract.RewardTerms` go in and its float64 reward comes out,
rounded once to float32.
"""

from __future__ import annotations

import numpy as np

from sim_server.families.contract import RewardTerms
from sim_server.kernels.slots import FamilyConstants, family_reward
from sim_server.rewards import RewardWeights


def reward_worlds(weights: tuple, constants: tuple, nearest: np.ndarray,
                  colliding: np.ndarray, detected: np.ndarray, arrivals: np.ndarray,
                  progress: np.ndarray, outside: np.ndarray, proximity: np.ndarray,
                  out: np.ndarray) -> None:
    """Template: ``out`` (K, N) float32, the family's reward of every UAV from its terms.

    ``weights`` is a :data:`~sim_server.rewards.RewardWeights` and ``constants`` the
    family's ``Constants``, as plain tuples; each term is (K, N), as
    :class:`~sim_server.families.contract.RewardTerms` names them.
    """
    w = RewardWeights(*weights)
    c = FamilyConstants(*constants)
    for k in range(out.shape[0]):
        for i in range(out.shape[1]):
            out[k, i] = family_reward(w, c, RewardTerms(
                nearest[k, i], colliding[k, i], detected[k, i], arrivals[k, i],
                progress[k, i], outside[k, i], proximity[k, i]))
