"""The layout of views, embedded in every recording as its default blueprint.

Left: the 3D battle in local ENU metres. Right, top to bottom: the map (WGS84), reward per
UAV, targets found and UAVs detected, the event log. Trails are the UAVs' trail entities
shown over a window of recent ticks (a per-entity visible time range); everything else is
shown at the time cursor.
"""

from __future__ import annotations

import rerun.blueprint as rrb

from acs_bridge.messages import RemoteInfo
from agents.viz import paths

TRAIL_TICKS = 300
"""How many ticks of past positions a trail shows."""
MAP_ZOOM = 12.5
"""Initial zoom of the map view (12-13 frames a 10 km area)."""


def trail_range(ticks: int = TRAIL_TICKS) -> rrb.VisibleTimeRanges:
    """Show the ``ticks`` ticks up to the time cursor."""
    return rrb.VisibleTimeRanges(
        timeline="tick", start=rrb.TimeRangeBoundary.cursor_relative(seq=-ticks),
        end=rrb.TimeRangeBoundary.cursor_relative())


def build_blueprint(info: RemoteInfo, world: int = 0, trail_ticks: int = TRAIL_TICKS
                    ) -> rrb.Blueprint:
    """The default blueprint for a recording of ``info``'s simulation."""
    n = info.engine.n_agents
    trail = trail_range(trail_ticks)
    battle = rrb.Spatial3DView(
        name=f"{info.engine.scenario} (world {world}): local ENU at origin, metres",
        origin=paths.WORLD,
        overrides={f"/{paths.uav_trail(i)}": trail for i in range(n)})
    mapping = rrb.MapView(
        name="Map (WGS84)", origin=paths.MAP, zoom=MAP_ZOOM,
        overrides={f"/{paths.map_uav_trail(i)}": trail for i in range(n)})
    rewards = rrb.TimeSeriesView(name="Reward per UAV", origin=f"{paths.PLOTS}/reward")
    mission = rrb.TimeSeriesView(name="Targets found, UAVs detected",
                                 origin=f"{paths.PLOTS}/mission")
    events = rrb.TextLogView(name="Events", origin=paths.EVENTS)
    return rrb.Blueprint(
        rrb.Horizontal(battle, rrb.Vertical(mapping, rewards, mission, events,
                                            row_shares=[3, 2, 2, 2]),
                       column_shares=[3, 2]),
        rrb.TimePanel(timeline="tick"),
        collapse_panels=False)
