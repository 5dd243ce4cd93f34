"""How closely the ``jsbsim`` engine follows the built-in kinematics, and how fast each runs.

Each standard manoeuvre is one list of commands (speed, direction relative to the starting
heading) given to both flight models from the same start (same layout, heading and speed, the
J3Cub's slowest speed if the scenario's is slower). The table reports the horizontal track
error (distance between the two UAVs at each tick: max and RMS) and the JSBSim UAV's largest
deviation from the flight altitude; the kinematic UAV never leaves it. Then engine steps per
second of each engine, whole ``step`` with a constant command. Run with ``python -m
bench.engine_track [--rate HZ]``.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from launch.cli import command_parser
from sim_server.config import Scenario, load_scenario
from sim_server.engine import AcsEngine
from sim_server.engines.jsbsim_engine import FDM_RATE_HZ, JsbsimEngine

SEED = 0
"""Layout seed of every run."""

Leg = tuple[int, float, float]
"""``(seconds, speed m/s, direction degrees counter-clockwise from the starting heading)``."""

MANOEUVRES: dict[str, list[Leg]] = {
    "straight and level 120 s": [(120, 25.0, 0.0)],
    "90-degree turn": [(60, 25.0, 90.0)],
    "180-degree turn": [(60, 25.0, 179.0)],  # 179: the short way round is unambiguous
    "speed 20 -> 35 -> 15 m/s": [(40, 20.0, 0.0), (40, 35.0, 0.0), (40, 15.0, 0.0)],
    "full circle": [(10, 25.0, 120.0), (10, 25.0, 240.0), (20, 25.0, 360.0)],
}
"""The standard manoeuvres, as legs flown one after the other."""


def track_scenario(agents: int = 1) -> Scenario:
    """The wargame with ``agents`` UAVs starting at a speed the J3Cub can fly (22 m/s)."""
    s = load_scenario("wargame", agents=agents)
    return dataclasses.replace(s, uav=dataclasses.replace(s.uav, v_initial=22.0))


def fly(engine: AcsEngine, legs: list[Leg]) -> tuple[np.ndarray, np.ndarray]:
    """Fly ``engine``'s movement through ``legs`` from its seeded layout, with no sensing and
    no episode ends; return UAV 0's (ticks, 2) horizontal ENU positions and (ticks,) ENU up."""
    w, movement = engine.worlds, engine.movement
    w.reset_all(SEED)
    start = w.heading.copy()
    live = np.ones(w.n_worlds, bool)
    xy, up = [], []
    for seconds, speed, angle in legs:
        aim = start + np.radians(angle)
        direction = np.stack([np.cos(aim), np.sin(aim), np.zeros_like(aim)], -1)
        velocity = np.full(aim.shape, speed)
        for _ in range(seconds):
            movement.move(w, live, False, velocity, direction, engine.scenario.episode.dt)
            xy.append(w.pos.copy())
            up.append(movement.geodesy(w)().enu[..., 2])
    return np.array(xy)[:, 0, 0], np.array(up)[:, 0, 0]


def track_errors(rate_hz: float = FDM_RATE_HZ) -> list[dict[str, float | str]]:
    """Track error and altitude deviation of the jsbsim engine per manoeuvre, metres."""
    scenario = track_scenario()
    rows = []
    for name, legs in MANOEUVRES.items():
        kin_xy, _ = fly(AcsEngine(scenario), legs)
        jsb_xy, jsb_up = fly(JsbsimEngine(scenario, rate_hz=rate_hz), legs)
        err = np.hypot(*(jsb_xy - kin_xy).T)
        rows.append({"manoeuvre": name, "seconds": len(err), "track_max_m": err.max(),
                     "track_rms_m": float(np.sqrt(np.mean(err ** 2))),
                     "alt_dev_max_m": float(np.abs(jsb_up - scenario.uav.altitude_m).max())})
    return rows


def steps_per_second(engine: AcsEngine, seconds: float = 2.0) -> float:
    """Engine steps per second with the hold command, over about ``seconds`` of wall time."""
    engine.reset(SEED)
    velocity, direction = engine.hold_command()
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        engine.step(velocity, direction)
        steps += 1
    return steps / (time.perf_counter() - start)


def main(argv: list[str] | None = None) -> None:
    """Print the track-error table and the steps/s table."""
    parser = command_parser("python -m bench.engine_track", __doc__)
    parser.add_argument("--rate", type=float, default=FDM_RATE_HZ, help="JSBSim rate, Hz")
    args = parser.parse_args(argv)
    print(f"track error of jsbsim (J3Cub, {args.rate:g} Hz) against the built-in kinematics")
    print(f"{'manoeuvre':28} {'s':>4} {'max m':>8} {'RMS m':>8} {'alt dev m':>10}")
    for r in track_errors(args.rate):
        print(f"{r['manoeuvre']:28} {r['seconds']:4d} {r['track_max_m']:8.1f} "
              f"{r['track_rms_m']:8.1f} {r['alt_dev_max_m']:10.2f}")
    print(f"\n{'engine':8} {'K':>3} {'N':>3} {'steps/s':>9}")
    scenario = load_scenario("wargame", agents=3)
    for k in (1, 8):
        for label, engine in (("acs-like", AcsEngine(scenario, k)),
                              ("jsbsim", JsbsimEngine(scenario, k, rate_hz=args.rate))):
            print(f"{label:8} {k:3d} {3:3d} {steps_per_second(engine):9.1f}")


if __name__ == "__main__":
    main()
