"""Family ``wargame``: the paper's wargame, fully observed (the default family).

Radars and targets are placed at random and their positions are known to every UAV (the
paper's simplification of the POMDP). `wargame.toml` and `spread.toml` (no radars) use it.

**Observation**, per UAV i, in this order (positions horizontal ENU, kilometres):

| field          | size      | unit    | meaning                                               |
|----------------|-----------|---------|-------------------------------------------------------|
| `self_vel`     | 2         | 1/v_max | own east/north velocity divided by v_max              |
| `self_pos`     | 2         | km      | own position relative to the area centre              |
| `other_rel`    | 2 (N - 1) | km      | other UAVs' positions minus own, in UAV order, skip i |
| `radar_rel`    | 2 R       | km      | radar positions minus own                             |
| `target_rel`   | 2 T       | km      | target positions minus own                            |
| `target_found` | T         | flag    | 1 where the target has been found this episode        |

**Reward**, per UAV i, each step (the paper's equations (2)-(3) with the sign made
explicit, plus our terms; docs/scenarios.md, Reward)::

    r_i = - min_{j unfound} D(i, j) / distance_scale_m    (0 once every target is found)
          - collision_penalty * [i collides]              (the paper's C = -1)
          - detection_penalty * [i inside a radar range]  (ours: the paper only says "bypass")
          + arrival_bonus * (targets credited to i)       (ours: makes arrivals worth it)
          + progress_weight * (d_before - d_after) / distance_scale_m      (ours, 0: off)
          - boundary_penalty * [i outside the area square]                  (ours, 0: off)
          - proximity_penalty * sum_r max(0, (R + m - d(i, r)) / m)         (ours, 0: off)

Each UAV's reward depends only on the state, never on the order agents are read.

**Options** (``[family]``): none.

The observation and the reward are the compiled functions :func:`observe` and :func:`reward`,
which both kernels run; the column writers are shared with ``wargame_po``.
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

KM = 1_000.0
"""Metres per kilometre, the unit of every observed position."""


@dataclass(frozen=True)
class Options:
    """The wargame family has no options."""


class Constants(NamedTuple):
    """The wargame's observation and reward read no number but the ``[reward]`` weights."""


def rules(scenario: Scenario) -> list[tuple[bool, str]]:
    """No rules beyond the scenario file's own."""
    return []


def observation_fields(scenario: Scenario) -> tuple[ObservationField, ...]:
    """The named layout for the scenario's N UAVs, R radars and T targets."""
    n, r, t = scenario.uav.count, scenario.radar.count, scenario.n_targets
    return (
        ObservationField("self_vel", 2, "1/v_max", "own east/north velocity over v_max"),
        ObservationField("self_pos", 2, "km", "own east/north position from the area centre"),
        ObservationField("other_rel", 2 * (n - 1), "km",
                         "other UAVs' east/north positions minus own, in UAV order"),
        ObservationField("radar_rel", 2 * r, "km", "radar east/north positions minus own"),
        ObservationField("target_rel", 2 * t, "km", "target east/north positions minus own"),
        ObservationField("target_found", t, "flag", "1 where the target was already found"),
    )


def units_of(fields: tuple[ObservationField, ...], v_max: float) -> np.ndarray:
    """(D,) divisor of each column of ``fields``, by unit: v_max, :data:`KM` or 1.0 (flags)."""
    divisor = {"1/v_max": v_max, "km": KM, "flag": 1.0}
    return np.repeat([divisor[f.unit] for f in fields], [f.size for f in fields])


def observation_units(scenario: Scenario) -> np.ndarray:
    """Velocities over v_max, positions in km, flags as they are."""
    return units_of(observation_fields(scenario), float(scenario.uav.v_max))


def constants(scenario: Scenario) -> Constants:
    """No constants."""
    return Constants()


@kernel(inline="always")
def write_own(raw: np.ndarray, i: int, world: World) -> int:
    """Write UAV i's velocity and position (``self_vel``, ``self_pos``); return the next column."""
    raw[i, 0] = world.vel[i, 0]
    raw[i, 1] = world.vel[i, 1]
    raw[i, 2] = world.pos[i, 0]
    raw[i, 3] = world.pos[i, 1]
    return 4


@kernel(inline="always")
def write_offsets(raw: np.ndarray, i: int, at: int, points: np.ndarray, own_x: float,
                  own_y: float) -> int:
    """Write each row of ``points`` (P, 2) minus (own_x, own_y) from column ``at`` on;
    return the next column."""
    for p in range(points.shape[0]):
        raw[i, at] = points[p, 0] - own_x
        raw[i, at + 1] = points[p, 1] - own_y
        at += 2
    return at


@kernel(inline="always")
def write_others(raw: np.ndarray, i: int, at: int, world: World) -> int:
    """Write the other UAVs' positions minus UAV i's, in UAV order (``other_rel``)."""
    own_x, own_y = world.pos[i, 0], world.pos[i, 1]
    for j in range(world.pos.shape[0]):
        if j != i:
            raw[i, at] = world.pos[j, 0] - own_x
            raw[i, at + 1] = world.pos[j, 1] - own_y
            at += 2
    return at


@kernel(inline="always")
def write_flags(raw: np.ndarray, i: int, at: int, flags: np.ndarray) -> int:
    """Write 1.0 or 0.0 for each of ``flags`` from column ``at`` on; return the next column."""
    for f in range(flags.shape[0]):
        raw[i, at + f] = 1.0 if flags[f] else 0.0
    return at + flags.shape[0]


@kernel(inline="always")
def observe(world: World, constants: Constants, raw: np.ndarray) -> None:
    """Every UAV's observation, in the card's order: own velocity and position, then the
    other UAVs, radars and targets relative to it, then the found flags."""
    for i in range(world.pos.shape[0]):
        own_x, own_y = world.pos[i, 0], world.pos[i, 1]
        at = write_own(raw, i, world)
        at = write_others(raw, i, at, world)
        at = write_offsets(raw, i, at, world.radar_xy, own_x, own_y)
        at = write_offsets(raw, i, at, world.target_xy, own_x, own_y)
        write_flags(raw, i, at, world.found)


@kernel(inline="always")
def reward(weights: RewardWeights, constants: Constants, terms: RewardTerms) -> float:
    """One UAV's reward: the card's formula with the scenario's ``[reward]`` weights.

    ``terms.progress`` is the potential-based shaping term (Ng et al. 1999, discount left
    out); it, ``terms.outside`` and ``terms.proximity`` only count when their weights are not
    0 (the engine computes them only then).
    """
    w, t = weights, terms
    value = (-t.nearest / w.distance_scale_m - w.collision_penalty * t.colliding
             - w.detection_penalty * t.detected + w.arrival_bonus * t.arrivals)
    if w.progress_weight != 0.0:
        value = value + w.progress_weight * t.progress / w.distance_scale_m
    if w.boundary_penalty != 0.0:
        value = value - w.boundary_penalty * t.outside
    if w.proximity_penalty != 0.0:
        value = value - w.proximity_penalty * t.proximity
    return value
