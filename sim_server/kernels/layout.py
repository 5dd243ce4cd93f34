"""Compiled layouts: :func:`sim_server.layout.generate_layout`'s rejection sampling in numba.

The kernel reads the world generator's doubles from a block drawn beforehand with
``rng.random`` (numba could take the ``np.random.Generator`` itself, but unboxing one costs
about 20 µs a call, several times the layout), turns each into ``low + (high - low) * u`` as
numpy's ``Generator.uniform`` does, and says how many it used; the generator is then wound
back over the ones it did not use (PCG64's ``advance`` modulo its 2^128 period), so its state
afterwards is the reference's. The acceptance tests are the reference's (``hypot`` of the
differences, the C library's, as ``np.hypot``; short-circuited as its ``and``, which draws
nothing) and so are the retries: a layout whose entity finds no place in
:data:`~sim_server.layout.MAX_TRIES` draws is drawn again, up to
:data:`~sim_server.layout.LAYOUT_TRIES` times. Layouts and generator states are bit for bit the
reference's (``tests/test_compiled_engine.py``); a generator that is not a fresh-state PCG64
(never so in ``BatchedWorlds``) is handed to the reference instead.
"""

from __future__ import annotations

import math

import numpy as np

from sim_server import layout as reference
from sim_server.config import Scenario, ScenarioError
from sim_server.kernels.cache import kernel
from sim_server.layout import LAYOUT_TRIES, MAX_TRIES, Layout

WHAT = ("radar", "target", "UAV start")
"""Entity kinds in placing order (failure codes 1, 2, 3)."""
FIRST_BLOCK = 128
"""Doubles drawn for a layout at first; four times more each time a block runs out."""
_BLOCKS: dict[tuple[int, int, int], int] = {}
"""(N, R, T) -> the block size that last sufficed for such a layout (a first guess)."""
PERIOD = 1 << 128
"""PCG64's period: advancing by ``PERIOD - n`` winds the generator back ``n`` draws."""
OUT_OF_DRAWS = -1
""":func:`draw_layouts`'s code when the block of doubles ran out."""


@kernel(inline="always")
def _far_from(x: float, y: float, others: np.ndarray, count: int, distance: float) -> bool:
    """Whether (x, y) is further than ``distance`` from each of the first ``count`` rows."""
    for m in range(count):  # noqa: SIM110 (numba compiles no generator expression)
        if not math.hypot(others[m, 0] - x, others[m, 1] - y) > distance:
            return False
    return True


@kernel()
def _place(u: np.ndarray, cursor: np.ndarray, out: np.ndarray, half: float, tries: int,
           own: float, first: np.ndarray, n_first: int, d_first: float,
           second: np.ndarray, n_second: int, d_second: float) -> int:
    """Fill ``out`` with points of [-half, half]^2 further than ``own`` from those already
    placed, ``d_first`` from ``first[:n_first]`` and ``d_second`` from ``second[:n_second]``,
    from the doubles ``u[cursor[0]:]``; 0 when placed, 1 when a point found no place in
    ``tries`` draws, :data:`OUT_OF_DRAWS` when ``u`` ran out."""
    scale = half - -half
    for placed in range(out.shape[0]):
        for _ in range(tries):
            at = cursor[0]
            if at + 2 > u.shape[0]:
                return OUT_OF_DRAWS
            x = -half + scale * u[at]
            y = -half + scale * u[at + 1]
            cursor[0] = at + 2
            if (_far_from(x, y, out, placed, own) and _far_from(x, y, first, n_first, d_first)
                    and _far_from(x, y, second, n_second, d_second)):
                out[placed, 0] = x
                out[placed, 1] = y
                break
        else:
            return 1
    return 0


@kernel()
def draw_layouts(u: np.ndarray, half: float, det: float, surv: float, spacing: float,
                 min_start: float, tries: int, attempts: int, radars: np.ndarray,
                 targets: np.ndarray, uavs: np.ndarray, headings: np.ndarray
                 ) -> tuple[int, int]:
    """Up to ``attempts`` layouts, as ``layout._draw_layout`` draws them, from the doubles
    ``u``; return (code, doubles used). Code 0: one fitted (written to ``radars`` ..
    ``headings``); 1, 2, 3: the last attempt's radars, targets or UAV starts did not fit;
    :data:`OUT_OF_DRAWS`: ``u`` is too short. ``spacing`` is the UAVs' collision range."""
    cursor = np.zeros(1, np.int64)
    code = 0
    for _ in range(attempts):
        code = _place(u, cursor, radars, half * 0.8, tries, det, radars, 0, 0.0, radars, 0,
                      0.0)
        if code == 0:
            code = _place(u, cursor, targets, half * 0.9, tries, 2 * surv, radars,
                          radars.shape[0], det + surv, radars, 0, 0.0)
            code = 2 if code == 1 else code
        if code == 0:
            code = _place(u, cursor, uavs, half, tries, 4 * spacing, radars, radars.shape[0],
                          det, targets, targets.shape[0], min_start)
            code = 3 if code == 1 else code
        if code == OUT_OF_DRAWS:
            return code, 0
        if code == 0:
            at = cursor[0]
            if at + headings.shape[0] > u.shape[0]:
                return OUT_OF_DRAWS, 0
            for i in range(headings.shape[0]):
                headings[i] = -np.pi + (np.pi - -np.pi) * u[at + i]
            return 0, at + headings.shape[0]
    return code, cursor[0]


def generate_layout(s: Scenario, rng: np.random.Generator) -> Layout:
    """:func:`sim_server.layout.generate_layout`, compiled: the same layout from the same
    generator (left in the same state), or the same :class:`ScenarioError`."""
    bits = rng.bit_generator
    if type(bits) is not np.random.PCG64 or bits.state["has_uint32"]:
        return reference.generate_layout(s, rng)  # advance() would drop a buffered half
    n, r, t = s.uav.count, s.radar.count, s.n_targets
    radars, targets, uavs = np.empty((r, 2)), np.empty((t, 2)), np.empty((n, 2))
    headings = np.empty(n)
    block = _BLOCKS.get((n, r, t), FIRST_BLOCK)
    while True:
        u = rng.random(block)
        code, used = draw_layouts(u, s.area.size_m / 2, float(s.radar.detection_range_m),
                                  float(s.uav.surveillance_range_m),
                                  float(s.uav.collision_range_m),
                                  float(s.target.min_start_distance_m), MAX_TRIES,
                                  LAYOUT_TRIES, radars, targets, uavs, headings)
        if code != OUT_OF_DRAWS:
            break
        bits.advance(PERIOD - block)
        block *= 4
    used = int(used)  # a numpy integer when the kernel runs as plain Python
    bits.advance(PERIOD - (block - used))
    _BLOCKS[n, r, t] = max(FIRST_BLOCK, min(block, 2 * used))
    if code:
        count = (r, t, n)[code - 1]
        raise ScenarioError(f"cannot place {count} {WHAT[code - 1]}s within {MAX_TRIES} draws "
                            f"({LAYOUT_TRIES} layouts tried): the area is too small for "
                            "the ranges and counts asked")
    return Layout(radar_xy=radars, target_xy=targets, uav_xy=uavs, uav_heading=headings)
