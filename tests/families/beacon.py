"""Family ``beacon``: the test suite's own family, to show that a new kind of task is one
module and one TOML file (``tests/scenarios/beacon.toml``), nothing else.

Each UAV is told only its velocity and where the nearest target not found yet is; it is
rewarded for closing on it. Layouts, flight, sensing, events and episode ends are the engine's.

**Observation**, per UAV i, in this order:

| field         | size | unit    | meaning                                                    |
|---------------|------|---------|------------------------------------------------------------|
| `self_vel`    | 2    | 1/v_max | own east/north velocity divided by v_max                   |
| `beacon_rel`  | 2    | km      | nearest unfound target minus own position; 0 once all found |
| `found_share` | 1    | share   | the share of the targets found this episode                |

**Reward**, per UAV i, each step::

    r_i = arrival_bonus * (targets credited to i) - D(i, nearest unfound) / beacon_scale_m
          - collision_penalty * [i collides]

**Options** (``[family]``):

| key              | type  | default | unit | meaning                              | rule |
|------------------|-------|---------|------|--------------------------------------|------|
| `beacon_scale_m` | float | `500.0` | m    | the distance term is in these units  | > 0  |
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from acs_bridge.engine import ObservationField
from sim_server.config import Scenario
from sim_server.families.contract import RewardTerms, World
from sim_server.kernels.cache import kernel
from sim_server.rewards import RewardWeights


@dataclass(frozen=True)
class Options:
    """The ``[family]`` keys of ``beacon``."""

    beacon_scale_m: float = 500.0
    """The reward's distance term is divided by this, m."""


class Constants(NamedTuple):
    """What ``reward`` reads besides the ``[reward]`` weights."""

    scale_m: float
    """``beacon_scale_m``."""


def rules(scenario: Scenario) -> list[tuple[bool, str]]:
    """The scale must be positive."""
    return [(scenario.family.options.beacon_scale_m > 0,
             "[family] beacon_scale_m must be positive")]


def observation_fields(scenario: Scenario) -> tuple[ObservationField, ...]:
    """Own velocity, the nearest unfound target, the share found."""
    return (ObservationField("self_vel", 2, "1/v_max", "own east/north velocity over v_max"),
            ObservationField("beacon_rel", 2, "km", "nearest unfound target minus own"),
            ObservationField("found_share", 1, "share", "share of the targets found"))


def observation_units(scenario: Scenario) -> np.ndarray:
    """v_max, km, and the target count (the share is the found count over it)."""
    v_max = float(scenario.uav.v_max)
    return np.array([v_max, v_max, 1_000.0, 1_000.0, float(scenario.n_targets)])


def constants(scenario: Scenario) -> Constants:
    """The scale option."""
    return Constants(scenario.family.options.beacon_scale_m)


@kernel(inline="always")
def observe(world: World, constants: Constants, raw: np.ndarray) -> None:
    """Velocity, the offset to the nearest unfound target (first on a tie), the found count."""
    count = 0.0
    for t in range(world.found.shape[0]):
        count += 1.0 if world.found[t] else 0.0
    for i in range(world.pos.shape[0]):
        raw[i, 0] = world.vel[i, 0]
        raw[i, 1] = world.vel[i, 1]
        best, best_d2 = -1, np.inf
        for t in range(world.found.shape[0]):
            if not world.found[t] and world.d2_target[i, t] < best_d2:
                best, best_d2 = t, world.d2_target[i, t]
        raw[i, 2] = world.target_xy[best, 0] - world.pos[i, 0] if best >= 0 else 0.0
        raw[i, 3] = world.target_xy[best, 1] - world.pos[i, 1] if best >= 0 else 0.0
        raw[i, 4] = count


@kernel(inline="always")
def reward(weights: RewardWeights, constants: Constants, terms: RewardTerms) -> float:
    """The card's reward."""
    return (weights.arrival_bonus * terms.arrivals - terms.nearest / constants.scale_m
            - weights.collision_penalty * terms.colliding)
