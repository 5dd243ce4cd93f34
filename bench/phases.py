"""Per-phase cost of one tick on the hot path, in microseconds (best of a few repeats).

The phases are what a lockstep tick does on each side: the server decodes and validates the
command, steps the engine, builds and encodes the frame; the client decodes the frame and
encodes its next command (``frame_decode`` is the eager decoder, ``frame_read`` what a
client runs: the lazy, checked :func:`~acs_bridge.validate.read_frame`). ``lla_pyproj`` is
the part of the engine step spent in PROJ turning every UAV's ECEF position into
latitude/longitude/height; ``reset_all_worlds`` is one reset of every world at once (what
happens every ``max_steps`` ticks when all episodes run to the limit).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from acs_bridge.geodesy import ecef_to_lla
from acs_bridge.messages import Command, command_from_bytes, frame_from_bytes
from acs_bridge.validate import read_frame
from bench.measure import SEED, fixed_command, wargame_stepper

REPEATS = 5
"""Timed repeats per phase; the best one is reported."""


def best_us(body: Callable[[], object], budget_s: float) -> float:
    """Best mean time of ``body`` in microseconds over :data:`REPEATS` batches."""
    body()
    start = time.perf_counter()
    body()
    once = max(time.perf_counter() - start, 1e-7)
    per_batch = max(1, int(budget_s / REPEATS / once))
    best = float("inf")
    for _ in range(REPEATS):
        start = time.perf_counter()
        for _ in range(per_batch):
            body()
        best = min(best, (time.perf_counter() - start) / per_batch)
    return best * 1e6


def tick_phases(worlds: int, budget_s: float = 0.5) -> dict[str, float]:
    """Microseconds of each hot-path phase for ``worlds`` worlds of the 4-UAV wargame."""
    stepper = wargame_stepper(worlds)
    engine, book = stepper.engine, stepper.book
    agents = engine.info.agents
    velocity, direction = fixed_command(worlds)
    v64, d64 = velocity.astype(np.float64), direction.astype(np.float64)
    command = Command("bench", 0, agents, velocity, direction)
    command_bytes = command.to_bytes("bench")
    decoded = command_from_bytes(command_bytes, worlds)
    frame = stepper.step(Command("bench", stepper.tick, agents, velocity, direction))
    frame_bytes = frame.to_bytes()
    ecef = frame.state.uav["ecef"]

    def staged_step() -> None:
        book.stage(decoded, book.validate(decoded, decoded.tick))
        stepper.step_staged()

    phases = {
        "command_decode": lambda: command_from_bytes(command_bytes, worlds),
        "command_validate": lambda: book.validate(decoded, decoded.tick),
        "engine_step": lambda: engine.step(v64, d64),
        "lla_pyproj": lambda: ecef_to_lla(ecef),
        "stepper_tick": staged_step,
        "frame_encode": frame.to_bytes,
        "frame_decode": lambda: frame_from_bytes(frame_bytes),
        "frame_read": lambda: read_frame(frame_bytes, engine.info),
        "command_encode": lambda: command.to_bytes("bench"),
    }
    out = {name: round(best_us(body, budget_s / len(phases)), 1)
           for name, body in phases.items()}
    start = time.perf_counter()
    engine.reset(SEED + 1)  # every world at once, as at the end of synchronised episodes
    out["reset_all_worlds"] = round((time.perf_counter() - start) * 1e6, 1)
    out["frame_bytes"] = len(frame_bytes)
    return out
