"""The batched state of K worlds as numpy arrays with a leading world dimension.

Each world has its own ``np.random.Generator``; all of them are spawned from the one seed of
a reset, so a reset seed fixes every later layout, auto-resets included.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import NamedTuple

import numpy as np

from acs_bridge.engine import (
    STATUS_ARRIVED,
    STATUS_COLLIDING,
    STATUS_DETECTED,
    STATUS_WAS_DETECTED,
)
from acs_bridge.geodesy import LocalFrame, ecef_to_lla
from sim_server.config import Scenario
from sim_server.layout import Layout, generate_layout
from sim_server.sensors import fold
from sim_server.tuning import LARGE_BATCH_UAVS

_POOL: list[ThreadPoolExecutor] = []
"""The process's geodesy helper thread, once started (see :func:`_geodesy_pool`)."""
_POOL_LOCK = threading.Lock()
if hasattr(os, "register_at_fork"):  # a forked child has no helper thread: start a new one
    os.register_at_fork(after_in_child=_POOL.clear)


class UavGeodesy(NamedTuple):
    """Where the UAVs are, in the three frames a frame reports."""

    enu: np.ndarray
    """(K, N, 3) local east/north/up, metres."""
    ecef: np.ndarray
    """(K, N, 3) WGS84 ECEF, metres."""
    lla: np.ndarray
    """(K, N, 3) latitude deg, longitude deg, ellipsoidal height m (through PROJ)."""


class BatchedWorlds:
    """Positions, speeds, headings, layouts and flags of K worlds."""

    def __init__(self, scenario: Scenario, n_worlds: int, frame: LocalFrame) -> None:
        k, n = n_worlds, scenario.uav.count
        r, t = scenario.radar.count, scenario.n_targets
        self.scenario = scenario
        self.frame = frame
        self.n_worlds = k
        self.pos = np.zeros((k, n, 2))
        self.speed = np.zeros((k, n))
        self.heading = np.zeros((k, n))
        self.radar_xy = np.zeros((k, r, 2))
        self.target_xy = np.zeros((k, t, 2))
        self.found = np.zeros((k, t), dtype=bool)
        self.detected = np.zeros((k, n), dtype=bool)
        self.was_detected = np.zeros((k, n), dtype=bool)
        self.arrived = np.zeros((k, n), dtype=bool)
        self.contacts = np.zeros((k, n, n), dtype=bool)
        self.done = np.zeros(k, dtype=bool)
        self.episode = np.zeros(k, dtype=np.int32)
        self.episode_step = np.zeros(k, dtype=np.int32)
        self.radar_truth = {"enu": np.zeros((k, r, 3)), "lla": np.zeros((k, r, 3)),
                            "ecef": np.zeros((k, r, 3)),
                            "range_m": np.full((k, r), scenario.radar.detection_range_m,
                                               dtype=np.float32)}
        self.target_truth = {"enu": np.zeros((k, t, 3)), "lla": np.zeros((k, t, 3)),
                             "ecef": np.zeros((k, t, 3))}
        self.rngs: list[np.random.Generator] = []
        self.generate_layout: Callable[[Scenario, np.random.Generator], Layout] = generate_layout
        """Draws one world's layout (:func:`sim_server.layout.generate_layout`, or its
        compiled twin ``sim_server.kernels.layout.generate_layout``: the same layouts)."""
        self.on_reset: list[Callable[[BatchedWorlds, np.ndarray], None]] = []
        """Called as ``hook(self, worlds)`` after :meth:`reset_worlds` drew new layouts."""

    def reset_all(self, seed: int | None) -> None:
        """Reseed every world from ``seed`` and draw fresh layouts."""
        children = np.random.SeedSequence(seed).spawn(self.n_worlds)
        self.rngs = [np.random.default_rng(c) for c in children]
        self.episode[:] = 0
        self.reset_worlds(np.arange(self.n_worlds))

    def reset_worlds(self, worlds: np.ndarray) -> None:
        """Start a new episode in each of ``worlds``, each from its own generator.

        The static truth arrays are replaced, not written in place, so a state returned
        earlier keeps showing the layout it was taken from. The geodesy of every reset
        world's radars and targets is done in one batch (one PROJ call per kind). Then every
        :attr:`on_reset` hook is told which worlds were reset.
        """
        if len(worlds) == 0:
            return
        worlds = np.asarray(worlds, dtype=np.intp)
        self.radar_truth = {key: value.copy() for key, value in self.radar_truth.items()}
        self.target_truth = {key: value.copy() for key, value in self.target_truth.items()}
        for w in worlds:
            self._reset_world(int(w))
        for truth in (self.radar_truth, self.target_truth):
            ecef = self.frame.enu_to_ecef(truth["enu"][worlds])
            truth["ecef"][worlds] = ecef
            truth["lla"][worlds] = ecef_to_lla(ecef)
        for hook in self.on_reset:
            hook(self, worlds)

    def _reset_world(self, w: int) -> None:
        """Start a new episode in world ``w`` (static truth arrays already detached).

        Writes the radars' and targets' ENU truth; :meth:`reset_worlds` adds ECEF and lla.
        """
        layout = self.generate_layout(self.scenario, self.rngs[w])
        self.pos[w] = layout.uav_xy
        self.heading[w] = layout.uav_heading
        self.speed[w] = self.scenario.uav.v_initial
        self.radar_xy[w] = layout.radar_xy
        self.target_xy[w] = layout.target_xy
        for flags in (self.found, self.detected, self.was_detected, self.arrived, self.contacts):
            flags[w] = False
        self.done[w] = False
        self.episode_step[w] = 0
        for truth, xy in ((self.radar_truth, layout.radar_xy),
                          (self.target_truth, layout.target_xy)):
            truth["enu"][w, :, :2] = xy
            truth["enu"][w, :, 2] = 0.0

    def velocity_xy(self) -> np.ndarray:
        """(K, N, 2) float64 east/north velocity, m/s: speed times (cos, sin) of heading."""
        vel = np.empty((*self.heading.shape, 2))
        np.cos(self.heading, out=vel[..., 0])
        np.sin(self.heading, out=vel[..., 1])
        vel *= self.speed[..., None]
        return vel

    def uav_geodesy(self, pos: np.ndarray | None = None) -> UavGeodesy:
        """ENU, ECEF and lat/lon/alt of UAVs at ``pos`` (default: the current positions).

        Depends on nothing but ``pos``, so it may run on a helper thread (see
        :meth:`uav_geodesy_async`) while the rest of a step is computed.
        """
        pos = self.pos if pos is None else pos
        k, n, _ = pos.shape
        enu = np.empty((k, n, 3))
        enu[..., :2] = pos
        enu[..., 2] = self.scenario.uav.altitude_m
        ecef = self.frame.enu_to_ecef(enu)
        return UavGeodesy(enu, ecef, ecef_to_lla(ecef))

    def uav_geodesy_async(self) -> Callable[[], UavGeodesy]:
        """Start :meth:`uav_geodesy` of the current positions; call the result to get it.

        Large batches (from :data:`~sim_server.tuning.LARGE_BATCH_UAVS` UAVs) go to a helper
        thread (PROJ and BLAS release the GIL, so the engine keeps sensing meanwhile); small
        ones are computed when asked for. Either way the
        numbers are the same. ``self.pos`` is replaced, never written, until then.
        """
        pos = self.pos
        if pos.shape[0] * pos.shape[1] < LARGE_BATCH_UAVS:
            return lambda: self.uav_geodesy(pos)
        return _geodesy_pool().submit(self.uav_geodesy, pos).result

    def uav_truth(self, velocity: np.ndarray, geodesy: UavGeodesy) -> dict[str, np.ndarray]:
        """UAV positions (ENU, lat/lon/alt, ECEF), velocity and status bits, from the state's
        (K, N, 2) ``velocity`` (:meth:`velocity_xy`) and ``geodesy`` (:meth:`uav_geodesy`)."""
        enu, ecef, lla = geodesy
        k, n, _ = enu.shape
        vel = np.zeros((k, n, 3), dtype=np.float32)
        vel[..., :2] = velocity
        status = self.detected.view(np.uint8) * np.uint8(STATUS_DETECTED)
        colliding = fold(np.logical_or, self.contacts, -1)
        status |= colliding.view(np.uint8) * np.uint8(STATUS_COLLIDING)
        status |= self.was_detected.view(np.uint8) * np.uint8(STATUS_WAS_DETECTED)
        status |= self.arrived.view(np.uint8) * np.uint8(STATUS_ARRIVED)
        return {"enu": enu, "lla": lla, "ecef": ecef, "vel_enu": vel, "status": status}


def _geodesy_pool() -> ThreadPoolExecutor:
    """The process's one geodesy helper thread, started on first use."""
    with _POOL_LOCK:
        if not _POOL:
            _POOL.append(ThreadPoolExecutor(max_workers=1, thread_name_prefix="acs-geodesy"))
        return _POOL[0]
