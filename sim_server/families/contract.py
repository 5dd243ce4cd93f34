"""What a scenario family module provides, and what the engine hands its compiled functions.

The engine flies, senses and keeps the state; a family says what each UAV observes and how it
is rewarded, each written once, as a compiled function that both kernels run (numpy's sensing
and the compiled step call the same two functions; nothing is written a second time):

- ``observe(world, constants, raw)`` writes the observation values of every UAV of one
  :class:`World` into ``raw`` (N, D) float64; the engine divides each column by its
  ``observation_units`` divisor and rounds once to float32;
- ``reward(weights, constants, terms)`` returns one UAV's float reward from its
  :class:`RewardTerms` and the scenario's ``[reward]`` numbers
  (:data:`~sim_server.rewards.RewardWeights`, by name); the engine stores it as float32.

Both are numba-compiled (``@kernel(inline="always")`` from :mod:`sim_server.kernels.cache`);
what they call must be compiled too. ``constants`` is the family's ``Constants`` (a
``NamedTuple`` of numbers, from ``constants(scenario)``), read by name as well.
``sim_server.families`` finds a family by name and checks that it has every part of
:data:`PARTS`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, NamedTuple, Protocol

import numpy as np

from acs_bridge.engine import ObservationField

if TYPE_CHECKING:
    from sim_server.config import Scenario
    from sim_server.rewards import RewardWeights


class World(NamedTuple):
    """One world's state after a step, as ``observe`` reads it (horizontal ENU, metres)."""

    pos: np.ndarray
    """(N, 2) float64 UAV positions."""
    vel: np.ndarray
    """(N, 2) float64 UAV velocities, m/s."""
    radar_xy: np.ndarray
    """(R, 2) float64 radar positions."""
    target_xy: np.ndarray
    """(T, 2) float64 target positions."""
    found: np.ndarray
    """(T,) bool: targets found this episode."""
    d2_uav: np.ndarray
    """(N, N) float64 squared distances between UAVs (``dx * dx + dy * dy``)."""
    d2_radar: np.ndarray
    """(N, R) float64 squared distances from each UAV to each radar."""
    d2_target: np.ndarray
    """(N, T) float64 squared distances from each UAV to each target."""


class RewardTerms(NamedTuple):
    """What the engine sensed for one UAV on a step, for ``reward`` to combine."""

    nearest: float
    """m to the nearest unfound target after the step (0 when none is left); along
    radar-free routes with ``[reward] route_distance``."""
    colliding: bool
    """In contact with another UAV."""
    detected: bool
    """Inside a radar's detection range."""
    arrivals: float
    """Targets credited to the UAV on this step."""
    progress: float
    """m closed on the nearest target unfound when the step began; 0.0 when ``[reward]
    progress_weight`` is 0 (not computed)."""
    outside: bool
    """Outside the mission area; False when ``[reward] boundary_penalty`` is 0 (not
    computed)."""
    proximity: float
    """Depth into the zones beyond the radars' ranges, summed over radars, in margins
    (:func:`~sim_server.rewards.radar_proximity`); 0.0 when ``[reward] proximity_penalty``
    is 0 (not computed)."""


class Family(Protocol):
    """A family module: its docstring is its card (observation fields by name, reward)."""

    Options: type
    """Frozen dataclass of the family's ``[family]`` keys besides ``name`` (may be empty)."""
    Constants: type
    """``NamedTuple`` of the numbers ``observe`` and ``reward`` read (may be empty)."""

    def rules(self, scenario: Scenario) -> list[tuple[bool, str]]:
        """(holds, message) for every rule the scenario's options must keep."""
        ...

    def observation_fields(self, scenario: Scenario) -> tuple[ObservationField, ...]:
        """The named observation layout, sent in ``info.observation``."""
        ...

    def observation_units(self, scenario: Scenario) -> np.ndarray:
        """(D,) float64 divisor of each observation column (1.0 for flags)."""
        ...

    def constants(self, scenario: Scenario) -> Any:
        """The ``Constants`` of ``scenario``."""
        ...

    def observe(self, world: World, constants: Any, raw: np.ndarray) -> None:
        """Compiled: write every UAV's raw observation values into ``raw`` (N, D)."""
        ...

    def reward(self, weights: RewardWeights, constants: Any, terms: RewardTerms) -> float:
        """Compiled: one UAV's reward on a step."""
        ...


PARTS = ("Options", "Constants", "rules", "observation_fields", "observation_units",
         "constants", "observe", "reward")
"""The names a family module must define (:class:`Family`)."""
