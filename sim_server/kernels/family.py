"""The compiled parts of one scenario's family, as the engine calls them.

:class:`FamilyKernels` holds the family's copies of the kernel templates
(:mod:`sim_server.kernels.specialise`) with what they read: the observation units, the
``[reward]`` weights and the family's constants. The numpy kernel observes and rewards through
:meth:`FamilyKernels.observe` and :meth:`FamilyKernels.reward`; the compiled step calls
:attr:`FamilyKernels.sense`. Both thereby run the one definition the family module gives.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from sim_server.families import load_family
from sim_server.kernels.observe import observe_worlds
from sim_server.kernels.reward import reward_worlds
from sim_server.kernels.sense import sense
from sim_server.kernels.specialise import specialise
from sim_server.rewards import reward_weights

if TYPE_CHECKING:
    from sim_server.config import Scenario


def as_float64(values: np.ndarray, shape: tuple[int, ...] | None = None) -> np.ndarray:
    """``values`` (broadcast to ``shape`` if given) as a writable C-contiguous float64 array:
    itself if it is one (another layout, or a read-only array, would be another type to
    numba, compiled once more)."""
    if shape is not None and np.shape(values) != shape:
        values = np.broadcast_to(values, shape)
    out = np.ascontiguousarray(values, dtype=np.float64)
    return out if out.flags.writeable else out.copy()


class FamilyKernels:
    """The family of ``scenario``: its compiled observation, reward and step."""

    def __init__(self, scenario: Scenario) -> None:
        name = scenario.family.name
        family = load_family(name)
        self.name = name
        """The family's name, as the scenario gives it."""
        self.unit = as_float64(family.observation_units(scenario))
        """(D,) divisor of each observation column."""
        size = sum(f.size for f in family.observation_fields(scenario))
        if self.unit.shape != (size,):
            raise ValueError(f"family {name!r}: observation_units gives {self.unit.size} "
                             f"units for {size} observation columns")
        self.weights = tuple(reward_weights(scenario.reward))
        """The scenario's :data:`~sim_server.rewards.RewardWeights`, as a plain tuple."""
        self.constants = tuple(family.constants(scenario))
        """The family's ``Constants`` of the scenario, as a plain tuple."""
        self._observe = specialise(observe_worlds, name)
        self._reward = specialise(reward_worlds, name)

    @property
    def sense(self) -> Any:
        """The family's compiled :func:`~sim_server.kernels.sense.sense`."""
        return specialise(sense, self.name)

    def observe(self, pos: np.ndarray, vel: np.ndarray, radar_xy: np.ndarray,
                target_xy: np.ndarray, found: np.ndarray, d2: np.ndarray) -> np.ndarray:
        """(K, N, D) float32 observations of the state (``d2``: ``Geometry.d2`` of it)."""
        k, n = pos.shape[:2]
        obs = np.empty((k, n, self.unit.size), np.float32)
        self._observe(as_float64(pos), as_float64(vel), radar_xy, target_xy, found, d2,
                      self.constants, self.unit, obs)
        return obs

    def reward(self, nearest: np.ndarray, colliding: np.ndarray, detected: np.ndarray,
               arrivals: np.ndarray, progress: np.ndarray | None, outside: np.ndarray | None,
               proximity: np.ndarray | None) -> np.ndarray:
        """(K, N) float32 rewards from the (K, N) terms of a step; None: a term not computed
        (its weight is 0), passed as zeros."""
        out = np.empty(nearest.shape, np.float32)
        zeros = np.zeros(nearest.shape)
        self._reward(self.weights, self.constants, nearest, colliding, detected, arrivals,
                     zeros if progress is None else progress,
                     zeros.astype(bool) if outside is None else outside,
                     zeros if proximity is None else proximity, out)
        return out
