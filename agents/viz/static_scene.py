"""What is logged once, with ``static=True``: frame conventions, area, ground, axes, styles.

Facts that only some engines report (area size, flight altitude, surveillance range, all in
``info.details``) are drawn when present and skipped otherwise.
"""

from __future__ import annotations

import numpy as np
import rerun as rr

from acs_bridge.geodesy import LocalFrame
from acs_bridge.messages import RemoteInfo
from agents.viz import paths, style
from agents.viz.shapes import ground_grid, square

AXIS_LENGTH_M = 1000.0
"""Length of the east/north/up arrows drawn at the origin."""
UAV_RADIUS_UI = -7.0
"""UAV point size (negative: UI points, independent of zoom)."""
TRAIL_RADIUS_UI = -2.0
"""Trail point size, UI points."""
SITE_RADIUS_UI = -6.0
"""Radar station and target point size, UI points."""


def detail(info: RemoteInfo, name: str) -> float | None:
    """A numeric engine fact from ``info.details``, or None if the engine does not report it."""
    value = info.engine.details.get(name)
    return float(value) if isinstance(value, int | float) and not isinstance(value, bool) else None


def log_static_scene(rec: rr.RecordingStream, info: RemoteInfo, world: int) -> None:
    """Log the static part of the recording."""
    _log_frame_facts(rec, info, world)
    _log_area(rec, info)
    _log_styles(rec, info)


def _log_frame_facts(rec: rr.RecordingStream, info: RemoteInfo, world: int) -> None:
    """The ENU frame: Z up, and (exact, float64) where it sits in ECEF."""
    engine = info.engine
    frame = LocalFrame(*engine.origin)
    rec.log(paths.WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log(paths.WORLD, rr.AnyValues(
        origin_lla=frame.origin_lla, origin_ecef=frame.origin_ecef,
        enu_to_ecef_rotation=frame.rotation.ravel(),
        sim=info.sim, scenario=engine.scenario, engine=engine.engine, world=world,
        n_worlds=engine.n_worlds, dt_s=engine.dt, agents=list(engine.agents)), static=True)
    rec.log(paths.AXES, rr.Arrows3D(
        vectors=np.eye(3) * AXIS_LENGTH_M,
        colors=np.array([0xE74C3CFF, 0x2ECC71FF, 0x3498DBFF], dtype=np.uint32),
        labels=["east", "north", "up"]), static=True)


def _log_area(rec: rr.RecordingStream, info: RemoteInfo) -> None:
    """The mission area at the ground and at flight altitude; the curved ground grid."""
    size = detail(info, "area_size_m")
    if size is None:
        return
    half = size / 2.0
    frame = LocalFrame(*info.engine.origin)
    altitude = detail(info, "flight_altitude_m")
    outlines = [square(half, 0.0)] + ([square(half, altitude)] if altitude else [])
    rec.log(paths.AREA, rr.LineStrips3D(outlines, colors=style.AREA_COLOUR,
                                        radii=rr.components.Radius.ui_points(1.0)), static=True)
    rec.log(paths.GROUND, rr.LineStrips3D(ground_grid(frame, half), colors=0x80808060,
                                          radii=rr.components.Radius.ui_points(0.5)),
            static=True)
    corners = frame.enu_to_lla(square(half, 0.0))
    rec.log(paths.MAP_AREA, rr.GeoLineStrings(lat_lon=[corners[:, :2]],
                                              colors=style.AREA_COLOUR,
                                              radii=rr.components.Radius.ui_points(2.0)),
            static=True)


def _log_styles(rec: rr.RecordingStream, info: RemoteInfo) -> None:
    """Sizes, shapes and series names that hold for the whole recording."""
    engine = info.engine
    surveillance = detail(info, "surveillance_range_m")
    for i in range(engine.n_agents):
        rec.log(paths.uav(i), rr.Points3D.from_fields(radii=UAV_RADIUS_UI, show_labels=True),
                static=True)
        if surveillance is not None:
            rec.log(paths.uav(i), rr.Ellipsoids3D.from_fields(
                half_sizes=[(surveillance, surveillance, 0.0)],
                colors=style.SURVEILLANCE_COLOUR, fill_mode="MajorWireframe"), static=True)
        rec.log(paths.uav_trail(i), rr.Points3D.from_fields(radii=TRAIL_RADIUS_UI), static=True)
        rec.log(paths.map_uav(i), rr.GeoPoints.from_fields(radii=UAV_RADIUS_UI), static=True)
        rec.log(paths.map_uav_trail(i), rr.GeoPoints.from_fields(radii=TRAIL_RADIUS_UI),
                static=True)
    for j in range(engine.n_radars):
        rec.log(paths.radar(j), rr.Points3D.from_fields(
            radii=SITE_RADIUS_UI, colors=style.RADAR_COLOUR, labels=f"radar {j}"), static=True)
    for k in range(engine.n_targets):
        rec.log(paths.target(k), rr.Points3D.from_fields(
            radii=SITE_RADIUS_UI, labels=f"target {k}"), static=True)
        rec.log(paths.map_target(k), rr.GeoPoints.from_fields(radii=SITE_RADIUS_UI),
                static=True)
    rec.log(paths.REWARD, rr.SeriesLines(names=list(engine.agents)), static=True)
    rec.log(paths.MISSION, rr.SeriesLines(names=["targets found", "UAVs detected now"]),
            static=True)
