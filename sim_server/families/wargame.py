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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from acs_bridge.engine import ObservationField
from sim_server.config import Scenario
from sim_server.families.contract import RewardTerms, Snapshot

KM = 1_000.0
"""Metres per kilometre, the unit of every observed position."""


@dataclass(frozen=True)
class Options:
    """The wargame family has no options."""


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


class ObservationBuilder:
    """Fills the (K, N, D) observation array from a :class:`Snapshot`."""

    def __init__(self, scenario: Scenario) -> None:
        n = scenario.uav.count
        m = n + scenario.radar.count + scenario.n_targets
        self.v_max = scenario.uav.v_max
        self.others = np.array([[j for j in range(n) if j != i] for i in range(n)],
                               dtype=np.intp).reshape(n, n - 1)
        self._others_flat = (np.arange(n)[:, None] * m + self.others).ravel()
        sizes = [f.size for f in observation_fields(scenario)]
        self.slices = np.cumsum([0, *sizes])
        """Start of each field, then the size D."""
        self.size = int(self.slices[-1])

    def observe(self, snapshot: Snapshot) -> np.ndarray:
        """Observations from the positions, velocities, relative positions and found flags.

        Every position value is the float64 ``(other - own) / KM`` rounded once to float32.
        """
        pos, vel, (rel, _), found = snapshot
        k, n, _ = pos.shape
        s = self.slices
        obs = np.empty((k, n, self.size), dtype=np.float32)
        _divide_into(obs[..., s[0]:s[1]], vel, self.v_max)
        _divide_into(obs[..., s[1]:s[2]], pos, KM)
        others = np.take(rel.reshape(k, -1, 2), self._others_flat, axis=1)
        _divide_into(obs[..., s[2]:s[3]], others.reshape(k, n, -1), KM)
        _divide_into(obs[..., s[3]:s[5]], rel[:, :, n:].reshape(k, n, -1), KM)
        obs[..., s[5]:s[6]] = found[:, None, :]
        return obs


def make_observer(scenario: Scenario) -> ObservationBuilder:
    """The wargame observation of ``scenario``."""
    return ObservationBuilder(scenario)


def reward(scenario: Scenario, terms: RewardTerms) -> np.ndarray:
    """(K, N) float32 rewards: the card's formula with the scenario's ``[reward]`` weights.

    ``terms.progress`` is the potential-based shaping term (Ng et al. 1999, discount left
    out); it and ``terms.outside`` only count when their weights are not 0.
    """
    cfg = scenario.reward
    value = (-terms.nearest / cfg.distance_scale_m
             - cfg.collision_penalty * terms.colliding
             - cfg.detection_penalty * terms.detected
             + cfg.arrival_bonus * terms.arrivals)
    if cfg.progress_weight:
        value = value + cfg.progress_weight * terms.progress / cfg.distance_scale_m
    if cfg.boundary_penalty:
        value = value - cfg.boundary_penalty * terms.outside
    if cfg.proximity_penalty:
        value = value - cfg.proximity_penalty * terms.proximity
    return value.astype(np.float32)


def _divide_into(out: np.ndarray, values: np.ndarray, divisor: float) -> None:
    """``out[...] = values / divisor``: divided in float64, then rounded once to ``out``'s dtype."""
    np.divide(values, divisor, out=out, dtype=np.float64, casting="unsafe")
