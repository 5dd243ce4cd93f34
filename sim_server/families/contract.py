"""What a scenario family module provides, and what the engine hands it each step.

The engine flies, senses and keeps the state; a family turns that state into each UAV's
observation (:class:`Snapshot` -> (K, N, D) float32) and the sensed :class:`RewardTerms` into
its reward. A family is a module (see :class:`Family`); ``sim_server.families`` finds it by
name.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple, Protocol

import numpy as np

from acs_bridge.engine import ObservationField
from sim_server.sensors import Geometry

if TYPE_CHECKING:
    from sim_server.config import Scenario


class Snapshot(NamedTuple):
    """The state of K worlds an observation is built from (horizontal ENU, metres)."""

    pos: np.ndarray
    """(K, N, 2) float64 UAV positions."""
    vel: np.ndarray
    """(K, N, 2) float64 UAV velocities, m/s."""
    geometry: Geometry
    """Every entity seen from every UAV: ``rel`` (K, N, N + R + T, 2) offsets and ``d2``
    (K, N, N + R + T) squared distances; entity columns are UAVs, radars, targets."""
    found: np.ndarray
    """(K, T) bool: targets found this episode."""


class RewardTerms(NamedTuple):
    """What the engine sensed on a step, per UAV, for a family's reward."""

    nearest: np.ndarray
    """(K, N) m to the nearest unfound target after the step (0 when none is left)."""
    colliding: np.ndarray
    """(K, N) bool: in contact with another UAV."""
    detected: np.ndarray
    """(K, N) bool: inside a radar's detection range."""
    arrivals: np.ndarray
    """(K, N) targets credited to the UAV on this step."""
    progress: np.ndarray | float
    """(K, N) m closed on the nearest target unfound when the step began; 0.0 when
    ``[reward] progress_weight`` is 0 (not computed)."""
    outside: np.ndarray | float
    """(K, N) bool: outside the mission area; 0.0 when ``[reward] boundary_penalty`` is 0
    (not computed)."""
    proximity: np.ndarray | float = 0.0
    """(K, N) depth into the zones beyond the radars' ranges, summed over radars, in margins;
    0.0 when ``[reward] proximity_penalty`` is 0 (not computed)."""


class Observer(Protocol):
    """Builds observations for one scenario (made once per engine)."""

    def observe(self, snapshot: Snapshot) -> np.ndarray:
        """(K, N, D) float32 observations, laid out as the family's observation fields."""
        ...


class Family(Protocol):
    """A family module: its docstring is its card (observation fields by name, reward)."""

    Options: type
    """Frozen dataclass of the family's ``[family]`` keys besides ``name`` (may be empty)."""

    def rules(self, scenario: Scenario) -> list[tuple[bool, str]]:
        """(holds, message) for every rule the scenario's options must keep."""
        ...

    def observation_fields(self, scenario: Scenario) -> tuple[ObservationField, ...]:
        """The named observation layout, sent in ``info.observation``."""
        ...

    def make_observer(self, scenario: Scenario) -> Observer:
        """The observation builder of ``scenario``."""
        ...

    def reward(self, scenario: Scenario, terms: RewardTerms) -> np.ndarray:
        """(K, N) float32 rewards of a step."""
        ...

