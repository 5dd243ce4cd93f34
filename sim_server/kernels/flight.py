"""Compiled flight: :class:`~sim_server.dynamics.KinematicFlight` and the position update of
:class:`~sim_server.movement.KinematicMovement`, fused in one loop over worlds and UAVs.

Bit for bit the numpy reference: the limits are the same comparisons as ``np.minimum`` and
``np.maximum`` (ties keep the first operand, NaN propagates), :func:`wrap_angle` is
``np.remainder``'s formula, ``cos`` and ``sin`` are the C library's (numpy's float64 ``cos`` and
``sin`` give the same bits, checked by the tests) and no operation is fused or reordered (no
fastmath). The one exception is ``arctan2``: numpy's is a SIMD approximation that differs
from the C library in the last bit for some inputs (up to 4.4e-16 rad, in about 7 % of random
inputs here), so the commanded headings are computed by numpy itself before the kernel
(:class:`~sim_server.kernels.step.CompiledStep`).
"""

from __future__ import annotations

import math

import numpy as np

from sim_server.kernels.cache import kernel

PI = math.pi
"""pi, as ``np.pi``."""
TWO_PI = 2 * math.pi
"""A full turn, as ``sim_server.dynamics.TWO_PI``."""


@kernel(inline="always")
def wrap_angle(angle: float) -> float:
    """``(angle + pi) % 2pi - pi`` for one value, as ``sim_server.dynamics.wrap_angle``.

    Numba's float ``%`` is CPython's: an exact ``fmod``, plus the divisor where the signs
    differ, +0.0 for a zero remainder; which is numpy's ``np.remainder`` formula too. Where
    the shifted angle lies in [-2pi, 4pi) (always in flight) one 2pi is added or subtracted
    instead, which gives the same bits (``dynamics.wrap_angle`` says why; a zero may come
    out as -0.0 instead of +0.0, and becomes the same -pi) without the slow ``fmod``.
    """
    shifted = angle + PI
    if shifted < -TWO_PI or not shifted < 2 * TWO_PI:  # NaN too
        return shifted % TWO_PI - PI
    if shifted < 0.0:
        return (shifted + TWO_PI) - PI
    if shifted >= TWO_PI:
        return (shifted - TWO_PI) - PI
    return shifted - PI


@kernel(inline="always")
def clip(value: float, low: float, high: float) -> float:
    """``np.minimum(np.maximum(value, low), high)`` for one value."""
    if value < low:
        value = low
    if value > high:
        value = high
    return value


@kernel()
def fly(speed: np.ndarray, heading: np.ndarray, pos: np.ndarray, v_cmd: np.ndarray,
        wanted: np.ndarray, live: np.ndarray, dt: float, dv_max: float, turn_max: float,
        v_min: float, v_max: float, new_speed: np.ndarray, new_heading: np.ndarray,
        new_pos: np.ndarray, vel: np.ndarray) -> None:
    """One kinematic step of every UAV of the ``live`` worlds; the others keep their state.

    ``speed``, ``heading``, ``v_cmd`` and ``wanted`` (the commanded heading) are (K, N),
    ``pos`` (K, N, 2); writes ``new_speed``, ``new_heading``, ``new_pos`` and the (K, N, 2)
    velocity ``vel`` of the new state (of every world, reset ones included).
    """
    k_worlds, n_uavs = speed.shape
    for k in range(k_worlds):
        mask = 1.0 if live[k] else 0.0
        for i in range(n_uavs):
            s = speed[k, i]
            h = heading[k, i]
            if live[k]:
                s = clip(s + clip(v_cmd[k, i] - s, -dv_max, dv_max), v_min, v_max)
                h = wrap_angle(h + clip(wrap_angle(wanted[k, i] - h), -turn_max, turn_max))
            new_speed[k, i] = s
            new_heading[k, i] = h
            vx = math.cos(h) * s
            vy = math.sin(h) * s
            vel[k, i, 0] = vx
            vel[k, i, 1] = vy
            new_pos[k, i, 0] = pos[k, i, 0] + (mask * vx) * dt
            new_pos[k, i, 1] = pos[k, i, 1] + (mask * vy) * dt
