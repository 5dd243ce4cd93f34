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


TWO_PI = 2 * np.pi
"""A full turn, radians."""

FAST_WRAP_MIN_SIZE = 64
"""Arrays at least this large are wrapped without ``np.remainder`` (see :func:`wrap_angle`)."""


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Wrap radians into [-pi, pi).

    The value is ``(angle + pi) % 2pi - pi``. For large arrays whose shifted angles all lie in
    [-2pi, 4pi) (always so in flight: a heading plus at most one turn) the remainder is taken
    by adding or subtracting one 2pi where needed, which is what ``np.remainder`` computes
    there, bit for bit: its ``fmod`` is exact (``a - 2pi`` is exact for ``a`` in [2pi, 4pi)
    by Sterbenz's lemma) and it adds 2pi to a negative ``fmod``. It is several times faster.
    """
    shifted = angle + np.pi
    if (not isinstance(shifted, np.ndarray) or shifted.size < FAST_WRAP_MIN_SIZE
            or not (shifted.min() >= -TWO_PI and shifted.max() < 2 * TWO_PI)):
        return shifted % TWO_PI - np.pi
    mod = np.where(shifted < 0, shifted + TWO_PI,
                   np.where(shifted >= TWO_PI, shifted - TWO_PI, shifted))
    return mod - np.pi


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
        """Move speed and heading toward the command within the limits.

        The limits are applied with ``np.minimum``/``np.maximum``, which equal ``np.clip`` here
        (no bound is zero, so no signed-zero tie can arise) at a fraction of its call cost.
        """
        dv_max = self.accel_max * dt
        turn_max = self.turn_rate_max * dt
        dv = np.minimum(np.maximum(v_cmd - speed, -dv_max), dv_max)
        new_speed = np.minimum(np.maximum(speed + dv, self.v_min), self.v_max)
        wanted = np.arctan2(dir_cmd[..., 1], dir_cmd[..., 0])
        turn = np.minimum(np.maximum(wrap_angle(wanted - heading), -turn_max), turn_max)
        return new_speed, wrap_angle(heading + turn)
