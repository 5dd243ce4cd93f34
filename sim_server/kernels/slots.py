"""The family's parts a kernel template calls, by the names the templates use.

A template (:func:`~sim_server.kernels.sense.sense`,
:func:`~sim_server.kernels.observe.observe_worlds`,
:func:`~sim_server.kernels.reward.reward_worlds`) is written once for every family and calls
``family_observe``, ``family_reward`` and ``FamilyConstants``;
:func:`~sim_server.kernels.specialise.specialise` compiles one copy of it per family with these
names bound to that family's ``observe``, ``reward`` and ``Constants``. The definitions here
only stand in for them: calling one is an error.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

SLOTS = {"family_observe": "observe", "family_reward": "reward", "FamilyConstants": "Constants"}
"""Name a template calls -> the family module's part bound to it."""


def family_observe(world: Any, constants: Any, raw: np.ndarray) -> None:
    """Stands in for the family's ``observe``."""
    raise NotImplementedError("a kernel template runs only as a family's specialised copy")


def family_reward(weights: Any, constants: Any, terms: Any) -> float:
    """Stands in for the family's ``reward``."""
    raise NotImplementedError("a kernel template runs only as a family's specialised copy")


class FamilyConstants(NamedTuple):
    """Stands in for the family's ``Constants``."""
