"""UAVs flown by JSBSim: one FDM with its :class:`Autopilot` per UAV per world.

:class:`JsbsimMovement` is a :class:`~sim_server.movement.Movement`, so the built-in engine's
sensing, rewards, observations, layouts and resets run unchanged on top of it. Positions are
JSBSim's own geodetic state (geodetic latitude, longitude, height above the WGS84 ellipsoid);
ECEF follows from it through PROJ and ENU from ECEF through the scenario's
:class:`~acs_bridge.geodesy.LocalFrame`, so the three frames agree by construction.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import jsbsim
import numpy as np

from acs_bridge.geodesy import lla_to_ecef
from sim_server.config import Scenario, ScenarioError
from sim_server.engines.jsbsim_autopilot import FT, Autopilot, Gains
from sim_server.world import BatchedWorlds, UavGeodesy

jsbsim.FGJSBBase().debug_lvl = 0  # no banner or load chatter on stdout

FULL_TRIM = 1
"""JSBSim's ``tFull`` trim mode: steady level flight at the initial speed."""


@dataclass(frozen=True)
class Airframe:
    """A JSBSim aircraft and the speeds the autopilot may fly it at (true airspeed, m/s)."""

    model: str
    """Aircraft folder name in the ``jsbsim`` package."""
    v_min: float
    """Slowest commandable speed: above the stall at the flight altitude, turns included."""
    v_max: float
    """Fastest commandable speed: level flight within full throttle."""


J3CUB = Airframe("J3Cub", v_min=22.0, v_max=38.0)
"""The Piper J3 Cub: stalls at 33 kt (17 m/s), trims level from 20 to 38 m/s at 1500 m."""


class JsbsimMovement:
    """Fly every UAV of every world with its own JSBSim FDM at ``rate_hz``."""

    def __init__(self, scenario: Scenario, airframe: Airframe = J3CUB, rate_hz: float = 60.0,
                 gains: Gains | None = None) -> None:
        u = scenario.uav
        self.v_min, self.v_max = max(u.v_min, airframe.v_min), min(u.v_max, airframe.v_max)
        if rate_hz <= 0:
            raise ValueError(f"the FDM rate must be positive, got {rate_hz} Hz")
        if self.v_min > self.v_max:
            raise ScenarioError(f"scenario {scenario.name!r} flies at {u.v_min}..{u.v_max} m/s, "
                             f"outside the {airframe.model}'s {airframe.v_min}.."
                             f"{airframe.v_max} m/s")
        self.substeps = max(1, round(scenario.episode.dt * rate_hz))
        self.fdm_dt = scenario.episode.dt / self.substeps
        self.v_initial = min(max(u.v_initial, self.v_min), self.v_max)
        self.airframe, self.gains = airframe, gains or Gains()
        self.accel_max, self.turn_rate_max = u.accel_max, math.radians(u.turn_rate_max_deg)
        k, n = 0, u.count
        self.pilots: list[list[Autopilot]] = []
        self._lla = np.zeros((k, n, 3))
        self._vel = np.zeros((k, n, 2))
        self._geodesy = UavGeodesy(self._lla, self._lla, self._lla)

    @property
    def rate_hz(self) -> float:
        """FDM steps per simulated second."""
        return 1.0 / self.fdm_dt

    def reset(self, worlds: BatchedWorlds, indices: np.ndarray) -> None:
        """New FDMs for worlds ``indices``, trimmed at each UAV's layout position, heading and
        the initial speed, at the flight altitude; the worlds' state is then JSBSim's."""
        k, n = worlds.pos.shape[:2]
        if len(self.pilots) != k:
            self.pilots = [[] for _ in range(k)]
            self._lla, self._vel = np.zeros((k, n, 3)), np.zeros((k, n, 2))
        start = worlds.uav_geodesy(worlds.pos[indices]).lla
        for row, world in enumerate(indices):
            self.pilots[world] = [self._new_pilot(start[row, i], worlds.heading[world, i])
                                  for i in range(n)]
        self._read(worlds, indices)

    def move(self, worlds: BatchedWorlds, live: np.ndarray, any_reset: bool,
             velocity: np.ndarray, direction: np.ndarray, dt: float) -> np.ndarray:
        """Run each live world's FDMs and autopilots one tick toward the command."""
        speed = np.clip(velocity, self.v_min, self.v_max).tolist()
        course = np.arctan2(direction[..., 0], direction[..., 1]).tolist()
        height = self._plane_height(worlds).tolist()
        steps, fdm_dt = range(self.substeps), self.fdm_dt
        indices = np.flatnonzero(live)
        for world in indices.tolist():
            for i, pilot in enumerate(self.pilots[world]):
                v, c, h = speed[world][i], course[world][i], height[world][i]
                run, update = pilot.fdm.run, pilot.update
                for _ in steps:
                    update(v, c, h, fdm_dt)
                    run()
        self._read(worlds, indices)
        return self._vel.copy()

    def geodesy(self, worlds: BatchedWorlds) -> Callable[[], UavGeodesy]:
        """Where JSBSim has the UAVs now (read at the last reset or move)."""
        geodesy = self._geodesy
        return lambda: geodesy

    def _new_pilot(self, lla: np.ndarray, heading: float) -> Autopilot:
        """A trimmed FDM at ``lla`` (height above the ellipsoid) flying ``heading`` (radians
        counter-clockwise from east) at the initial speed, and its autopilot."""
        fdm = jsbsim.FGFDMExec(None)
        fdm.set_debug_level(0)
        if not fdm.load_model(self.airframe.model):
            raise RuntimeError(f"JSBSim cannot load aircraft {self.airframe.model!r}")
        fdm.set_dt(self.fdm_dt)
        fdm["ic/lat-geod-deg"] = float(lla[0])
        fdm["ic/long-gc-deg"] = float(lla[1])
        fdm["ic/h-sl-ft"] = float(lla[2]) / FT
        fdm["ic/vt-fps"] = self.v_initial / FT
        fdm["ic/psi-true-deg"] = 90.0 - math.degrees(heading)
        fdm["propulsion/set-running"] = -1
        fdm["fcs/mixture-cmd-norm"] = 1.0
        fdm.run_ic()
        # JSBSim's sea level is not the ellipsoid: shift the start by the difference
        fdm["ic/h-sl-ft"] += (float(lla[2]) - fdm["position/geod-alt-ft"] * FT) / FT
        fdm.run_ic()
        try:
            fdm.do_trim(FULL_TRIM)
        except RuntimeError as err:
            raise RuntimeError(f"JSBSim cannot trim the {self.airframe.model} at "
                               f"{self.v_initial} m/s and {lla[2]:.0f} m: {err}") from err
        return Autopilot(fdm, self.gains, self.accel_max, self.turn_rate_max)

    def _read(self, worlds: BatchedWorlds, indices: np.ndarray) -> None:
        """Take the geodetic position and ground velocity of worlds ``indices`` from JSBSim
        and write every world's positions, speeds, headings and frames from it."""
        lla, vel = self._lla.copy(), self._vel.copy()
        for world in np.asarray(indices).tolist():
            for i, pilot in enumerate(self.pilots[world]):
                f = pilot.fdm
                lla[world, i] = (f["position/lat-geod-deg"], f["position/long-gc-deg"],
                                 f["position/geod-alt-ft"] * FT)
                vel[world, i] = (f["velocities/v-east-fps"] * FT,
                                 f["velocities/v-north-fps"] * FT)
        ecef = lla_to_ecef(lla)
        enu = worlds.frame.ecef_to_enu(ecef)
        self._lla, self._vel = lla, vel
        self._geodesy = UavGeodesy(enu, ecef, lla)
        worlds.pos = enu[..., :2].copy()
        worlds.speed = np.hypot(vel[..., 0], vel[..., 1])
        worlds.heading = np.arctan2(vel[..., 1], vel[..., 0])

    def _plane_height(self, worlds: BatchedWorlds) -> np.ndarray:
        """(K, N) height above the ellipsoid of the flight altitude's ENU plane at each UAV."""
        return worlds.uav_geodesy().lla[..., 2]
