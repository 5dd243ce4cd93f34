"""Frames of one world turned into columns, and frames placed on the recording's timeline.

The visualiser logs in batches: the frames taken off the ring in one go become one
:class:`WorldBatch`, whose arrays have a leading tick dimension (B), ready for Rerun's
``send_columns``. :class:`TickPlacer` decides where each frame goes on the ``tick`` timeline,
skips repeats, and counts frames the ring dropped.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from acs_bridge.messages import Frame


@dataclass(frozen=True)
class Layout:
    """Where the radars and targets of the world are, from one frame on (they move at resets)."""

    tick: int
    """Timeline tick the layout starts at."""
    time_s: float
    """Simulation time of that tick."""
    radar_enu: np.ndarray
    """(R, 3) radar positions, local ENU metres."""
    radar_lla: np.ndarray
    """(R, 3) radar latitude, longitude, height."""
    radar_ecef: np.ndarray
    """(R, 3) radar WGS84 ECEF metres."""
    radar_range_m: np.ndarray
    """(R,) detection ranges, metres."""
    target_enu: np.ndarray
    """(T, 3) target positions, local ENU metres."""
    target_lla: np.ndarray
    """(T, 3) target latitude, longitude, height."""
    target_ecef: np.ndarray
    """(T, 3) target WGS84 ECEF metres."""


@dataclass
class WorldBatch:
    """B consecutive logged frames of one world as columns (leading dimension B)."""

    ticks: np.ndarray
    """(B,) int64 timeline ticks."""
    times_s: np.ndarray
    """(B,) float64 simulation seconds."""
    uav_enu: np.ndarray
    """(B, N, 3) float64 UAV positions, local ENU metres, as in the frames."""
    uav_lla: np.ndarray
    """(B, N, 3) float64 UAV latitude deg, longitude deg, ellipsoidal height m."""
    uav_ecef: np.ndarray
    """(B, N, 3) float64 UAV WGS84 ECEF metres."""
    uav_vel: np.ndarray
    """(B, N, 3) float32 UAV velocity, ENU m/s."""
    uav_status: np.ndarray
    """(B, N) uint8 status bits."""
    reward: np.ndarray
    """(B, N) float32 reward of the step that produced each frame."""
    found: np.ndarray
    """(B, T) bool: target found so far this episode."""
    layouts: list[Layout] = field(default_factory=list)
    """Layouts that start inside this batch (first frame logged, and every reset)."""
    events: list[tuple[int, dict[str, Any]]] = field(default_factory=list)
    """(timeline tick, event) for events of this world and gateway events (world -1)."""
    gaps: list[tuple[int, int]] = field(default_factory=list)
    """(timeline tick, frames dropped just before it) where the ring dropped frames."""

    def __len__(self) -> int:
        return len(self.ticks)


def _layout(frame: Frame, world: int, tick: int, time_s: float) -> Layout:
    """The radar and target layout of ``world`` in ``frame``."""
    radar, target = frame.state.radar, frame.state.target
    return Layout(tick=tick, time_s=time_s, radar_enu=radar["enu"][world],
                  radar_lla=radar["lla"][world], radar_ecef=radar["ecef"][world],
                  radar_range_m=radar["range_m"][world], target_enu=target["enu"][world],
                  target_lla=target["lla"][world], target_ecef=target["ecef"][world])


def build_batch(placed: list[tuple[int, float, int, Frame]], world: int,
                need_layout: bool) -> WorldBatch:
    """Columns of ``world`` from (tick, time, dropped-before, frame) tuples, in timeline order.

    ``need_layout``: the first frame starts a layout even if it is not a reset frame (the
    visualiser joined mid-episode, or this is the first batch).
    """
    frames = [f for _, _, _, f in placed]
    uav = [f.state.uav for f in frames]
    batch = WorldBatch(
        ticks=np.array([t for t, _, _, _ in placed], dtype=np.int64),
        times_s=np.array([s for _, s, _, _ in placed], dtype=np.float64),
        uav_enu=np.stack([u["enu"][world] for u in uav]),
        uav_lla=np.stack([u["lla"][world] for u in uav]),
        uav_ecef=np.stack([u["ecef"][world] for u in uav]),
        uav_vel=np.stack([u["vel_enu"][world] for u in uav]),
        uav_status=np.stack([u["status"][world] for u in uav]),
        reward=np.stack([f.state.reward[world] for f in frames]),
        found=np.stack([f.state.target["found"][world] for f in frames]))
    for i, (tick, time_s, dropped, frame) in enumerate(placed):
        if frame.state.reset[world] or (need_layout and i == 0):
            batch.layouts.append(_layout(frame, world, tick, time_s))
        if dropped:
            batch.gaps.append((tick, dropped))
        batch.events.extend((tick, e) for e in frame.state.events
                            if e.get("world") in (world, -1))
    return batch


class TickPlacer:
    """Maps server ticks to timeline ticks: skips repeats, counts drops, survives resets.

    The server's tick grows by one per step and restarts at 0 on a reset request. The
    timeline ``tick`` equals the server tick until such a restart; after one, it continues
    from where it was (offset by the ticks already logged), so a recording never holds two
    runs on the same ticks.
    """

    def __init__(self, dt: float) -> None:
        self.dt = dt
        self.offset = 0
        self.last: int | None = None
        self.dropped = 0

    def place(self, frame: Frame) -> tuple[int, float, int] | None:
        """(timeline tick, sim time, frames dropped before it), or None to skip the frame."""
        tick, last = frame.tick, self.last
        restart = frame.applied_velocity is None and tick == 0
        if last is None or tick > last:
            gap = 0 if last is None else tick - last - 1
        elif restart:
            gap = 0
            if last > 0:
                self.offset += last + 1
        else:
            return None  # already logged (a repeat, or older than what we have)
        self.dropped += gap
        self.last = tick
        return tick + self.offset, frame.time_s + self.offset * self.dt, gap
