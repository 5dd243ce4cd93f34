"""Eager against lazy frame reading on the client side (``python -m bench.decode_bench``).

For a 1-world and a 1024-world 4-UAV wargame frame (after a few steps of the benchmark's
fixed command) it times :func:`~acs_bridge.validate.read_frame` with ``lazy=False`` (every
array built at once) and with ``lazy=True`` (checked from its bytes, arrays built on first
read), alone, followed by reading what an agent reads (``obs``, ``reward``, ``terminated``,
``truncated``), and followed by reading every field. Eager and lazy calls alternate, so both
see the same machine; figures are the minimum and median of single calls, in microseconds.

``--served SECONDS`` also runs the real two-process lockstep loop (``bench.measure.served``,
K = 1) for that long with the client reading eagerly, then lazily, twice each.
"""

from __future__ import annotations

import functools
import gc
import os
import statistics
import time
from collections.abc import Callable

import acs_bridge.frame_check
from acs_bridge.engine import EngineInfo
from acs_bridge.messages import Command, Frame
from acs_bridge.validate import read_frame
from bench.measure import fixed_command, served, wargame_stepper
from launch.cli import command_parser

STEPS = 3
"""Steps of the fixed command before the frame that is read (so it carries events)."""

ARRAYS = ("obs", "reward", "terminated", "truncated", "episode", "episode_step", "reset")


def agent_reads(frame: Frame) -> None:
    """What an agent reads of a frame."""
    s = frame.state
    s.obs, s.reward, s.terminated, s.truncated  # noqa: B018


def all_reads(frame: Frame) -> None:
    """Every field of a frame, every entity array included."""
    s = frame.state
    for name in ARRAYS:
        getattr(s, name)
    for group in (s.uav, s.radar, s.target):
        for value in group.values():
            value.shape  # noqa: B018
    s.events, frame.applied_velocity, frame.applied_direction, frame.applied_source  # noqa: B018


def frame_payload(worlds: int) -> tuple[bytes, EngineInfo, int]:
    """A stepped frame of ``worlds`` worlds, its engine info and its number of events."""
    stepper = wargame_stepper(worlds)
    info = stepper.engine.info
    velocity, direction = fixed_command(worlds)
    for _ in range(STEPS):
        frame = stepper.step(Command("bench", stepper.tick, info.agents, velocity, direction))
    return frame.to_bytes(), info, len(frame.state.events)


def paired_us(first: Callable[[], object], second: Callable[[], object], calls: int
              ) -> tuple[list[float], list[float]]:
    """Microseconds of ``calls`` single calls of each, alternating (after a warm-up)."""
    for _ in range(20):
        first(), second()
    gc.collect()
    clock = time.perf_counter
    a: list[float] = []
    b: list[float] = []
    for _ in range(calls):
        start = clock()
        first()
        middle = clock()
        second()
        b.append((clock() - middle) * 1e6)
        a.append((middle - start) * 1e6)
    return a, b


def row(label: str, eager: list[float], lazy: list[float]) -> str:
    """One table line: min and median of both, and eager / lazy of each."""
    e_min, e_med, l_min, l_med = (min(eager), statistics.median(eager), min(lazy),
                                  statistics.median(lazy))
    return (f"| {label:<34} | {e_min:8.1f} | {e_med:8.1f} | {l_min:8.1f} | {l_med:8.1f} "
            f"| {e_min / l_min:5.2f}x | {e_med / l_med:5.2f}x |")


def measure(worlds: int, calls: int) -> list[str]:
    """The table lines of one frame size."""
    payload, info, n_events = frame_payload(worlds)
    cases = (("read_frame", lambda f: None), ("read_frame + obs/reward/flags", agent_reads),
             ("read_frame + everything", all_reads))
    lines = [f"| K={worlds} ({len(payload)} B, {n_events} events)" + " |" * 7]
    for label, reads in cases:
        def eager(reads: Callable[[Frame], None] = reads) -> None:
            reads(read_frame(payload, info, lazy=False))

        def lazy(reads: Callable[[Frame], None] = reads) -> None:
            reads(read_frame(payload, info))
        lines.append(row(label, *paired_us(eager, lazy, calls)))
    return lines


def served_lines(seconds: float) -> list[str]:
    """Median lockstep tick of a real server child and a client reading eagerly or lazily."""
    lines = []
    try:
        for label in ("eager", "lazy", "eager", "lazy"):
            # the client calls read_frame by this module global: point it at one mode
            acs_bridge.frame_check.read_frame = functools.partial(read_frame, lazy=label == "lazy")
            timed = served(1, seconds)
            lines.append(f"served K=1, client {label:<5}: median tick {timed.p50_us:7.1f} us "
                         f"({timed.iterations} ticks)")
    finally:
        acs_bridge.frame_check.read_frame = read_frame
    return lines


def main() -> None:
    """Print the table."""
    parser = command_parser("python -m bench.decode_bench", __doc__)
    parser.add_argument("--calls", type=int, default=5000,
                        help="timed calls of each case at K=1 (a fifth of them at K=1024)")
    parser.add_argument("--served", type=float, default=0.0, metavar="SECONDS",
                        help="also time the real two-process loop for this long per run")
    args = parser.parse_args()
    before = os.getloadavg()
    lines = ["| case | eager min | eager median | lazy min | lazy median | min ratio "
             "| median ratio |", "|---|---:|---:|---:|---:|---:|---:|"]
    lines += measure(1, args.calls) + measure(1024, max(1, args.calls // 5))
    if args.served:
        lines += ["", *served_lines(args.served)]
    after = os.getloadavg()
    print("\n".join(lines))
    print(f"\nmicroseconds per call; ratio = eager / lazy; load average "
          f"{before[0]:.2f} before, {after[0]:.2f} after; {os.cpu_count()} CPUs")


if __name__ == "__main__":
    main()
