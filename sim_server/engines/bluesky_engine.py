"""The ``bluesky`` engine (``--engine bluesky``): the wargame with every UAV flown by BlueSky,
the open-source air traffic simulator (TU Delft), running in a process of its own.

The engine never imports BlueSky. It starts a loopback-only headless BlueSky server
(:mod:`sim_server.engines.bluesky_process`; or connects to a running one named by
``ACS_BLUESKY_SERVER=host:recv_port:send_port``) and talks to it only over BlueSky's own
network protocol (:mod:`sim_server.engines.bluesky_link`): ordinary stack commands (``CRE``,
``DEL``, ``HDG``, ``SPD``) and one topic of our BlueSky plugin
(:mod:`sim_server.engines.bluesky_plugin`, run inside BlueSky), which advances BlueSky exactly
one tick per ``step``, holds it, and answers with every aircraft's state. Radars, targets,
sensing, rewards, observations, layouts and resets are the built-in engine's own code (as
for the ``jsbsim`` engine): :class:`BlueskyMovement` is the flight model swapped in.

Units and conventions at the boundary (docs/engines.md, "Bridging an engine we do not own"):

- heading: our direction is a unit ENU vector; BlueSky's ``HDG`` is a compass heading in
  degrees (clockwise from north): ``atan2(east, north)``;
- speed: our speed is true airspeed (= ground speed, no wind) in m/s; BlueSky's ``SPD`` is
  calibrated airspeed in knots (values up to the CAS/Mach threshold are read as Mach), so the
  adapter converts TAS -> CAS at the aircraft's altitude (ISA) and m/s -> BlueSky's knot
  (0.514444 m/s);
- position: BlueSky reports latitude, longitude (degrees, in that order) and altitude in m;
  ECEF and ENU are computed from them with our geodesy (so the three frames agree to the
  millimetre by construction); BlueSky's altitude is taken as the WGS84 ellipsoidal height;
- clock: one ``step`` = ``dt`` seconds of BlueSky sim time, in ``simdt`` steps, then held.
"""

from __future__ import annotations

import dataclasses
import os
import re
import weakref
from collections.abc import Callable
from importlib import metadata

import numpy as np

from acs_bridge.geodesy import ecef_to_lla, lla_to_ecef
from sim_server.config import Scenario, ScenarioError, load_scenario
from sim_server.engine import AcsEngine
from sim_server.engines.bluesky_link import SERVER_ENV, SIM_DT_S, BlueskyError, BlueskyLink
from sim_server.engines.bluesky_process import BlueskyProcess, launch
from sim_server.world import BatchedWorlds, UavGeodesy

ENGINE_NAME = "bluesky"
"""``info.engine`` of this engine."""
AIRCRAFT = "EC35"
"""BlueSky (OpenAP) aircraft type flown: the Eurocopter EC135, a rotorcraft, which holds any
speed from 0 to 72 m/s CAS; BlueSky's fixed-wing types fly no slower than about 62 m/s, far
above the wargame's 12..35 m/s (and an unknown type silently becomes a B744)."""
OUR_ID = re.compile(r"W\d+U\d+")
"""Callsigns of our aircraft: ``W<world>U<uav>``."""
START_TIMEOUT_S = 120.0
"""How long BlueSky may take to start its server and sim node (about 6-10 s unloaded)."""
STEP_TIMEOUT_ENV = "ACS_BLUESKY_STEP_TIMEOUT_S"
STEP_TIMEOUT_S = 10.0
"""How long one step (or reset) may take before BlueSky is declared hung."""

KNOT = 0.514444
"""BlueSky's knot in m/s (``bluesky.tools.aero.kts``; the exact knot is 1852/3600)."""
FOOT = 0.3048
"""BlueSky's foot in m (exact)."""
_P0, _RHO0, _T0, _R, _LAPSE = 101325.0, 1.225, 288.15, 287.05287, -0.0065
_RHO_EXPONENT = 4.256848030018761
"""BlueSky's ISA density exponent in the troposphere (``bluesky.tools.aero.vatmos``); the
textbook ``g0 / (R L) - 1`` is 4.2559, which would put every speed 1.7e-5 off at 1500 m."""


def tas_to_cas(tas: np.ndarray, height_m: np.ndarray) -> np.ndarray:
    """Calibrated airspeed of true airspeed ``tas`` (m/s) at ``height_m`` in the ISA
    troposphere as BlueSky models it (what its autopilot holds), m/s."""
    temp = _T0 + _LAPSE * np.asarray(height_m)
    rho = _RHO0 * (temp / _T0) ** _RHO_EXPONENT
    p = rho * _R * temp
    qdyn = p * ((1.0 + rho * tas * tas / (7.0 * p)) ** 3.5 - 1.0)
    return np.sqrt(7.0 * _P0 / _RHO0 * ((qdyn / _P0 + 1.0) ** (2.0 / 7.0) - 1.0))


def cas_to_tas(cas: np.ndarray, height_m: np.ndarray) -> np.ndarray:
    """True airspeed of calibrated airspeed ``cas`` (m/s) at ``height_m`` (ISA), m/s."""
    temp = _T0 + _LAPSE * np.asarray(height_m)
    rho = _RHO0 * (temp / _T0) ** _RHO_EXPONENT
    p = rho * _R * temp
    qdyn = _P0 * ((1.0 + _RHO0 * cas * cas / (7.0 * _P0)) ** 3.5 - 1.0)
    return np.sqrt(7.0 * p / rho * ((1.0 + qdyn / p) ** (2.0 / 7.0) - 1.0))


def compass_deg(direction: np.ndarray) -> np.ndarray:
    """Compass heading (degrees clockwise from north, in [0, 360)) of ENU ``direction``s."""
    heading = np.degrees(np.arctan2(direction[..., 0], direction[..., 1])) % 360.0
    return np.where(heading >= 360.0, 0.0, heading)  # -1e-17 % 360 is 360.0


def bluesky_version() -> str:
    """The installed ``bluesky-simulator`` version; ImportError if there is none."""
    try:
        return metadata.version("bluesky-simulator")
    except metadata.PackageNotFoundError:
        raise ImportError("the bluesky engine needs BlueSky: pip install "
                          "'bluesky-simulator==1.1.1' (or the gateway's [bluesky] extra)"
                          ) from None


def _shutdown(link: BlueskyLink, process: BlueskyProcess | None) -> None:
    """Close the link and stop the BlueSky process we started (idempotent)."""
    try:
        link.close()
    finally:
        if process is not None:
            process.stop()


class BlueskyMovement:
    """Fly every UAV of every world as a BlueSky aircraft (``W<world>U<uav>``)."""

    def __init__(self, scenario: Scenario, n_worlds: int, aircraft: str = AIRCRAFT,
                 sim_dt: float = SIM_DT_S) -> None:
        u, dt = scenario.uav, scenario.episode.dt
        if abs(dt / sim_dt - round(dt / sim_dt)) > 1e-9 or dt < sim_dt:
            raise ScenarioError(f"scenario {scenario.name!r}: its tick of {dt} s is not a "
                                f"whole number of BlueSky steps of {sim_dt} s")
        self.version = bluesky_version()
        self.aircraft, self.sim_dt = aircraft, sim_dt
        self.step_timeout_s = float(os.environ.get(STEP_TIMEOUT_ENV, STEP_TIMEOUT_S))
        self.ids = [[f"W{k}U{i}" for i in range(u.count)] for k in range(n_worlds)]
        origin = scenario.origin
        self.height = float(origin.alt + u.altitude_m)
        """The altitude every aircraft holds: the flight plane's height above the origin."""
        server = os.environ.get(SERVER_ENV)
        self.process: BlueskyProcess | None = None
        if server:
            host, recv_port, send_port = server.rsplit(":", 2)
            self.link = BlueskyLink(host, int(recv_port), int(send_port))
        else:
            self.process = launch(sim_dt)
            self.link = BlueskyLink("127.0.0.1", self.process.recv_port,
                                    self.process.send_port, self.process.check_alive)
        self._known: set[str] = set()
        """Aircraft BlueSky had at the last answer (only those can be deleted)."""
        self._finalizer = weakref.finalize(self, _shutdown, self.link, self.process)
        try:
            self.link.wait_for_node(START_TIMEOUT_S)
            ready = self.link.request([], 0.0, [], START_TIMEOUT_S)  # the plugin answers
            self._known = set(ready["id"])
            self.cas_range = self._probe()
        except BaseException:
            self.close()
            raise
        self.server = self.link.where
        low = float(cas_to_tas(np.float64(max(self.cas_range[0], 0.0)), self.height))
        high = float(cas_to_tas(np.float64(self.cas_range[1]), self.height))
        self.v_min, self.v_max = max(u.v_min, low), min(u.v_max, high)
        if self.v_min > self.v_max:
            self.close()
            raise ScenarioError(f"scenario {scenario.name!r} flies at {u.v_min}..{u.v_max} "
                                f"m/s, outside BlueSky's {aircraft} ({low:.1f}..{high:.1f} "
                                f"m/s true airspeed at {self.height:.0f} m)")
        self.v_initial = min(max(u.v_initial, self.v_min), self.v_max)
        self._geodesy = UavGeodesy(*(np.zeros((n_worlds, u.count, 3)),) * 3)
        self._vel = np.zeros((n_worlds, u.count, 2))

    def close(self) -> None:
        """Stop BlueSky (if we started it) and close the connection."""
        self._finalizer()

    def _probe(self) -> tuple[float, float]:
        """Create one aircraft of our type, read its CAS envelope (m/s) and type, delete it."""
        probe = "ACSPROBE"
        stale = [acid for acid in self._known if acid == probe or OUR_ID.fullmatch(acid)]
        state = self.link.request(
            [*(f"DEL {acid}" for acid in stale),
             f"CRE {probe} {self.aircraft} 0 0 0 {self.height / FOOT:.9f} 40"], 0.0, [],
            self.step_timeout_s)
        row = state["id"].index(probe)
        self._known = set(self.link.request([f"DEL {probe}"], 0.0, [],
                                            self.step_timeout_s)["id"])
        if state["type"][row] != self.aircraft:
            raise BlueskyError(f"BlueSky does not know aircraft type {self.aircraft!r} (it "
                               f"made a {state['type'][row]})")
        return float(state["vmin"][row]), float(state["vmax"][row])

    # -- Movement --------------------------------------------------------------------------

    def _spawn(self, worlds: BatchedWorlds, indices: np.ndarray,
               any_reset: bool = False) -> list[str]:
        """Stack commands that (re)create the aircraft of worlds ``indices`` at their layout
        positions and headings, at the flight altitude and the initial speed (``any_reset``:
        they exist now, whatever the last answer said)."""
        enu = np.zeros((len(indices), worlds.pos.shape[1], 3))
        enu[..., :2] = worlds.pos[indices]
        enu[..., 2] = self.height - worlds.scenario.origin.alt
        lla = ecef_to_lla(worlds.frame.enu_to_ecef(enu))
        heading = (90.0 - np.degrees(worlds.heading[indices])) % 360.0
        knots = float(tas_to_cas(np.float64(self.v_initial), self.height)) / KNOT
        feet = self.height / FOOT
        commands = []
        for row, world in enumerate(np.asarray(indices).tolist()):
            for i, acid in enumerate(self.ids[world]):
                lat, lon = float(lla[row, i, 0]), float(lla[row, i, 1])
                if acid in self._known or any_reset:
                    commands.append(f"DEL {acid}")
                commands.append(f"CRE {acid} {self.aircraft} {lat:.12f} {lon:.12f} "
                                f"{heading[row, i]:.9f} {feet:.9f} {knots:.9f}")
        return commands

    def reset(self, worlds: BatchedWorlds, indices: np.ndarray) -> None:
        """(Re)create the aircraft of worlds ``indices``; the worlds' state is then BlueSky's."""
        state = self.link.request(self._spawn(worlds, indices), 0.0, [],
                                  self.step_timeout_s)
        self._read(worlds, state)

    def move(self, worlds: BatchedWorlds, live: np.ndarray, any_reset: bool,
             velocity: np.ndarray, direction: np.ndarray, dt: float) -> np.ndarray:
        """Command every live UAV (HDG, SPD), advance BlueSky ``dt``, read the state back.

        BlueSky has one clock for all worlds, so the aircraft of a world being reset (not
        live) are created again at their fresh layout after the advance."""
        speed = np.clip(velocity, self.v_min, self.v_max)
        knots = (tas_to_cas(speed, self._geodesy.lla[..., 2]) / KNOT).tolist()
        heading = compass_deg(direction).tolist()
        commands = []
        for world in np.flatnonzero(live).tolist():
            for i, acid in enumerate(self.ids[world]):
                commands += [f"HDG {acid} {heading[world][i]:.9f}",
                             f"SPD {acid} {knots[world][i]:.9f}"]
        after = self._spawn(worlds, np.flatnonzero(~live), True) if any_reset else []
        self._read(worlds, self.link.request(commands, dt, after, self.step_timeout_s))
        return self._vel.copy()

    def geodesy(self, worlds: BatchedWorlds) -> Callable[[], UavGeodesy]:
        """Where BlueSky had the UAVs at the last reset or move."""
        geodesy = self._geodesy
        return lambda: geodesy

    def _read(self, worlds: BatchedWorlds, state: dict) -> None:
        """Positions (lat, lon, alt), ground speeds and tracks of every UAV from ``state``."""
        row = {acid: j for j, acid in enumerate(state["id"])}
        self._known = set(row)
        missing = [acid for ids in self.ids for acid in ids if acid not in row]
        if missing:
            raise BlueskyError(f"BlueSky has no aircraft {', '.join(missing[:5])} (deleted "
                               "behind the engine's back?)")
        take = np.array([[row[acid] for acid in ids] for ids in self.ids])
        lla = np.stack([np.asarray(state[key], dtype=np.float64)[take]
                        for key in ("lat", "lon", "alt")], axis=-1)
        gs = np.asarray(state["gs"], dtype=np.float64)[take]
        track = np.radians(np.asarray(state["trk"], dtype=np.float64)[take])
        vel = np.stack([gs * np.sin(track), gs * np.cos(track)], axis=-1)
        ecef = lla_to_ecef(lla)
        enu = worlds.frame.ecef_to_enu(ecef)
        self._geodesy, self._vel = UavGeodesy(enu, ecef, lla), vel
        worlds.pos = enu[..., :2].copy()
        worlds.speed = gs
        worlds.heading = np.arctan2(vel[..., 1], vel[..., 0])


class BlueskyEngine(AcsEngine):
    """:class:`AcsEngine` whose UAVs are BlueSky aircraft (``aircraft``), BlueSky in its own
    process."""

    def __init__(self, scenario: Scenario, n_worlds: int = 1, aircraft: str = AIRCRAFT) -> None:
        if n_worlds < 1:
            raise ValueError(f"n_worlds must be at least 1, got {n_worlds}")
        movement = BlueskyMovement(scenario, n_worlds, aircraft)
        try:
            super().__init__(scenario, n_worlds, movement=movement)
        except BaseException:
            movement.close()
            raise
        details = {**self.info.details, "aircraft": aircraft,
                   "bluesky_version": movement.version, "bluesky_simdt_s": movement.sim_dt,
                   "v_initial": movement.v_initial,
                   "aircraft_cas_range": list(movement.cas_range),
                   "scenario_speed_range": [scenario.uav.v_min, scenario.uav.v_max],
                   "altitude_hold": "constant BlueSky altitude: the flight plane's height "
                                    "above the origin, read as ellipsoidal height",
                   "turn": "BlueSky's autopilot: 25 deg bank, rate g tan(bank) / speed",
                   "earth_model": "BlueSky integrates on a sphere; positions are its lat/lon"}
        self.info = dataclasses.replace(self.info, engine=ENGINE_NAME, v_min=movement.v_min,
                                        v_max=movement.v_max, details=details)

    def hold_command(self) -> tuple[np.ndarray, np.ndarray]:
        """Current ground speed (within the commandable range) and track of every UAV."""
        speed, direction = super().hold_command()
        return np.clip(speed, self.info.v_min, self.info.v_max), direction

    def close(self) -> None:
        """Stop BlueSky."""
        self.movement.close()


def make_engine(scenario: str, agents: int | None, worlds: int) -> BlueskyEngine:
    """:class:`BlueskyEngine` on a built-in scenario name or TOML path (``wargame``...)."""
    bluesky_version()  # a missing BlueSky is reported before anything starts
    return BlueskyEngine(load_scenario(scenario, agents=agents), n_worlds=worlds)


__all__ = ["AIRCRAFT", "ENGINE_NAME", "BlueskyEngine", "BlueskyError", "BlueskyMovement",
           "cas_to_tas", "compass_deg", "make_engine", "tas_to_cas"]
