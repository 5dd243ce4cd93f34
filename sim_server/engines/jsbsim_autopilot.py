"""A small autopilot for one JSBSim fixed-wing FDM: commanded speed, course and altitude in,
throttle, aileron, rudder and elevator out, run once per FDM step.

Three loops, each a proportional(-integral) law on JSBSim's own state:

- **speed**: the speed reference moves toward the command by at most ``accel_max`` per second
  (the scenario's limit); throttle is the trim throttle plus PI on the horizontal ground speed
  error, the integral frozen while the throttle is saturated the way it would push;
- **course**: the wanted turn rate is ``k_course`` times the course error, clipped at the
  scenario's turn-rate limit; the bank for it in a coordinated turn, ``atan(v * rate / g)``, is
  therefore the bank limit. Aileron tracks the bank (P on bank error, damping on roll rate);
  rudder cancels sideslip and damps yaw about the turn's yaw rate;
- **altitude**: climb rate demand ``k_alt`` times the height error (clipped), pitch demand PI on
  the climb-rate error, elevator P on pitch error with pitch-rate damping.

JSBSim sign conventions: positive aileron rolls right, positive elevator pitches nose down,
positive rudder yaws left (and raises sideslip).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

FT = 0.3048
"""Metres per foot (exact)."""
G = 9.80665
"""Standard gravity, m/s^2."""


@dataclass(frozen=True)
class Gains:
    """Autopilot gains (SI units, radians), tuned on the J3Cub at 60 Hz."""

    speed_p: float = 0.08
    """Throttle per m/s of speed error."""
    speed_i: float = 0.02
    """Throttle per m of integrated speed error."""
    course: float = 0.7
    """Wanted turn rate per radian of course error, 1/s."""
    bank_p: float = 2.0
    """Aileron per radian of bank error."""
    roll_damp: float = 0.1
    """Aileron per rad/s of roll rate."""
    sideslip: float = 1.0
    """Rudder per radian of sideslip."""
    yaw_damp: float = 0.5
    """Rudder per rad/s of yaw rate beyond the turn's."""
    alt: float = 0.6
    """Climb rate demand per metre of height error, 1/s."""
    climb_max: float = 2.5
    """Largest climb or sink rate demanded, m/s."""
    climb_p: float = 0.08
    """Pitch demand (rad) per m/s of climb-rate error."""
    climb_i: float = 0.1
    """Pitch demand (rad) per m of integrated climb-rate error."""
    pitch_i_max: float = 0.3
    """Bound of the integrated pitch demand, rad."""
    pitch_p: float = 4.0
    """Elevator per radian of pitch error."""
    pitch_damp: float = 1.0
    """Elevator per rad/s of pitch rate."""


def _clip(x: float, bound: float) -> float:
    """``x`` within [-bound, bound]."""
    return -bound if x < -bound else bound if x > bound else x


class Autopilot:
    """The autopilot of one FDM; create it on the trimmed FDM (it keeps the trim)."""

    def __init__(self, fdm, gains: Gains, accel_max: float, turn_rate_max: float) -> None:
        self.fdm = fdm
        self.gains = gains
        self.accel_max = accel_max
        self.turn_rate_max = turn_rate_max
        self.throttle_trim = fdm["fcs/throttle-cmd-norm"]
        self.pitch_trim = fdm["attitude/theta-rad"]
        self.speed_ref = fdm["velocities/vg-fps"] * FT
        self.speed_int = 0.0
        self.pitch_int = 0.0

    def update(self, speed: float, course: float, height: float, dt: float) -> None:
        """Set the controls for ``dt`` seconds toward ``speed`` m/s, ``course`` (radians
        clockwise from north) and ``height`` (m above the WGS84 ellipsoid)."""
        f, g = self.fdm, self.gains
        ve, vn = f["velocities/v-east-fps"] * FT, f["velocities/v-north-fps"] * FT
        ground_speed = math.hypot(ve, vn)
        self.speed_ref += _clip(speed - self.speed_ref, self.accel_max * dt)
        speed_err = self.speed_ref - ground_speed
        throttle = self.throttle_trim + g.speed_p * speed_err + self.speed_int
        if 0.0 < throttle < 1.0 or (throttle >= 1.0) != (speed_err > 0.0):  # anti-windup
            self.speed_int += g.speed_i * speed_err * dt
        throttle = min(1.0, max(0.0, throttle))

        course_err = (course - math.atan2(ve, vn) + math.pi) % (2 * math.pi) - math.pi
        rate = _clip(g.course * course_err, self.turn_rate_max)
        bank = f["attitude/phi-rad"]
        aileron = g.bank_p * (math.atan(ground_speed * rate / G) - bank) \
            - g.roll_damp * f["velocities/p-rad_sec"]
        rudder = -g.sideslip * f["aero/beta-rad"] \
            + g.yaw_damp * (f["velocities/r-rad_sec"] - rate * math.cos(bank))

        climb = _clip(g.alt * (height - f["position/geod-alt-ft"] * FT), g.climb_max)
        climb_err = climb - f["velocities/h-dot-fps"] * FT
        self.pitch_int = _clip(self.pitch_int + g.climb_i * climb_err * dt, g.pitch_i_max)
        pitch = self.pitch_trim + g.climb_p * climb_err + self.pitch_int
        elevator = g.pitch_damp * f["velocities/q-rad_sec"] \
            - g.pitch_p * (pitch - f["attitude/theta-rad"])

        f["fcs/throttle-cmd-norm"] = throttle
        f["fcs/aileron-cmd-norm"] = _clip(aileron, 1.0)
        f["fcs/rudder-cmd-norm"] = _clip(rudder, 1.0)
        f["fcs/elevator-cmd-norm"] = _clip(elevator, 1.0)
