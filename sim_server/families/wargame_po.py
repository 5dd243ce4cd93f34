"""Family ``wargame_po``: the wargame with radars observed only within a sensing range.

The paper's wargame is a POMDP that the paper (and family ``wargame``) simplifies by giving
every UAV every radar's position. Here a UAV sees a radar only while it is within
``radar_sensing_range_m`` (horizontal, <=) of it, as an on-board radar warning receiver
would; farther radars are masked. Targets are known as in the paper. Layouts, flight,
sensing, events, episode ends and the reward are the wargame's. `wargame_po.toml` uses it.

**Observation**, per UAV i, in this order (positions horizontal ENU, kilometres):

| field          | size      | unit    | meaning                                               |
|----------------|-----------|---------|-------------------------------------------------------|
| `self_vel`     | 2         | 1/v_max | own east/north velocity divided by v_max              |
| `self_pos`     | 2         | km      | own position relative to the area centre              |
| `other_rel`    | 2 (N - 1) | km      | other UAVs' positions minus own, in UAV order, skip i |
| `radar_rel`    | 2 R       | km      | radar position minus own where `radar_seen`, else 0   |
| `radar_seen`   | R         | flag    | 1 where the radar is within `radar_sensing_range_m`   |
| `target_rel`   | 2 T       | km      | target positions minus own                            |
| `target_found` | T         | flag    | 1 where the target has been found this episode        |

**Reward**: the wargame's (family ``wargame``), unchanged: a radar a UAV does not see still
costs ``detection_penalty`` when the UAV is inside its detection range.

**Options** (``[family]``):

| key                     | type  | default  | unit | meaning                         | rule |
|-------------------------|-------|----------|------|---------------------------------|------|
| `radar_sensing_range_m` | float | `3000.0` | m    | a UAV sees radars within this   | > 0  |
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from acs_bridge.engine import ObservationField
from sim_server.config import Scenario
from sim_server.families import wargame
from sim_server.families.contract import World
from sim_server.families.wargame import write_flags, write_offsets, write_others, write_own
from sim_server.kernels.cache import kernel
from sim_server.sensors import squared_range

reward = wargame.reward
"""The wargame's reward."""


@dataclass(frozen=True)
class Options:
    """The ``[family]`` keys of ``wargame_po``."""

    radar_sensing_range_m: float = 3_000.0
    """A radar within this horizontal distance (<=) of a UAV is in its observation, m."""


class Constants(NamedTuple):
    """What the partial observation reads."""

    seen_d2: float
    """The squared sensing bound (:func:`~sim_server.sensors.squared_range` of
    ``radar_sensing_range_m``): a radar is seen where its squared distance is <= it."""


def rules(scenario: Scenario) -> list[tuple[bool, str]]:
    """The sensing range must be positive."""
    options: Options = scenario.family.options
    return [(options.radar_sensing_range_m > 0,
             "[family] radar_sensing_range_m must be positive")]


def observation_fields(scenario: Scenario) -> tuple[ObservationField, ...]:
    """The wargame's layout with ``radar_seen`` after ``radar_rel``."""
    fields = wargame.observation_fields(scenario)
    at = [f.name for f in fields].index("radar_rel") + 1
    seen = ObservationField("radar_seen", scenario.radar.count, "flag",
                            "1 where the radar is within radar_sensing_range_m (then "
                            "radar_rel is its position minus own, else 0)")
    return (*fields[:at], seen, *fields[at:])


def observation_units(scenario: Scenario) -> np.ndarray:
    """The wargame's units, flags for ``radar_seen``."""
    return wargame.units_of(observation_fields(scenario), float(scenario.uav.v_max))


def constants(scenario: Scenario) -> Constants:
    """The squared sensing bound of the scenario's ``radar_sensing_range_m``."""
    options: Options = scenario.family.options
    return Constants(squared_range(options.radar_sensing_range_m))


@kernel(inline="always")
def observe(world: World, constants: Constants, raw: np.ndarray) -> None:
    """The wargame's observation with the radars beyond the sensing range zeroed, and the
    ``radar_seen`` flags after the radars."""
    n_radars = world.radar_xy.shape[0]
    for i in range(world.pos.shape[0]):
        own_x, own_y = world.pos[i, 0], world.pos[i, 1]
        at = write_own(raw, i, world)
        at = write_others(raw, i, at, world)
        flags = at + 2 * n_radars
        for r in range(n_radars):
            seen = world.d2_radar[i, r] <= constants.seen_d2
            raw[i, at] = world.radar_xy[r, 0] - own_x if seen else 0.0
            raw[i, at + 1] = world.radar_xy[r, 1] - own_y if seen else 0.0
            raw[i, flags + r] = 1.0 if seen else 0.0
            at += 2
        at = write_offsets(raw, i, flags + n_radars, world.target_xy, own_x, own_y)
        write_flags(raw, i, at, world.found)
