"""Flight models: turn a commanded speed and direction into the next speed and heading.

A flight model is any object with ``step(speed, heading, v_cmd, dir_cmd, dt)`` returning the
new ``(speed, heading)``; arrays carry a leading (K, N) batch. The default,
:class:`KinematicFlight`, is a rate-limited unicycle at fixed altitude: speed moves toward the
command by at most ``accel_max * dt`` and stays within [v_min, v_max]; heading turns toward the
commanded direction by at most ``turn_rate_max * dt``, the short way round.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


class FlightModel(Protocol):
    """What the engine needs from a flight model."""

    def step(self, speed: np.ndarray, heading: np.ndarray, v_cmd: np.ndarray,
             dir_cmd: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Return the speed (m/s) and heading (rad from east, CCW) after ``dt`` seconds."""
        ...


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Wrap radians into [-pi, pi)."""
    return (angle + np.pi) % (2 * np.pi) - np.pi


@dataclass(frozen=True)
class KinematicFlight:
    """Rate-limited kinematic unicycle: the built-in engine's flight model."""

    v_min: float
    """Minimum airspeed, m/s."""
    v_max: float
    """Maximum airspeed, m/s."""
    accel_max: float
    """Largest speed change per second, m/s^2."""
    turn_rate_max: float
    """Largest heading change per second, rad/s."""

    def step(self, speed: np.ndarray, heading: np.ndarray, v_cmd: np.ndarray,
             dir_cmd: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Move speed and heading toward the command within the limits."""
        dv = np.clip(v_cmd - speed, -self.accel_max * dt, self.accel_max * dt)
        new_speed = np.clip(speed + dv, self.v_min, self.v_max)
        wanted = np.arctan2(dir_cmd[..., 1], dir_cmd[..., 0])
        turn = np.clip(wrap_angle(wanted - heading), -self.turn_rate_max * dt,
                       self.turn_rate_max * dt)
        return new_speed, wrap_angle(heading + turn)
