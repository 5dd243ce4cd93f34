"""Cost per agent-step as the work grows: K worlds x N UAVs of the wargame, in process.

    python -m bench.scaling_bench --out /tmp/scaling.json --plot docs/figures/scaling.png
    python -m bench.scaling_bench --worlds 1 256 --agents 4 16 --budget 0.5 --numpy

For each K x N (default K in 1, 16, 256, 1024, 4096 x N in 3, 4, 16, 64) one wargame engine
of the compiled kernel (:func:`bench.kernel_bench.engine_and_command`: N UAVs, N targets,
4 radars, a fixed command) is timed in four phases: ``engine`` (``AcsEngine.step`` alone),
``stepper`` (``Stepper.step`` with a :class:`~acs_bridge.messages.Command`: validation, the
engine step and the frame), ``encode`` (``Frame.to_bytes``) and ``decode``
(:func:`acs_bridge.validate.read_frame` under the protocol's frame cap). Each phase gets an
equal share of ``--budget`` seconds of single calls, at least :data:`LEAST_CALLS` of them; the
fastest call (least disturbed on a shared machine) and the median are reported, in µs per call
and in ns per agent-step (the call's time over K x N). The full in-process tick is stepper +
encode + decode. Once an episode has ended (the next step would auto-reset its world), every
world is reset untimed before the next call, so no timed call pays a reset.

A case is skipped, with its reason printed and recorded, when its scenario cannot be laid out
in every world (64 UAVs and 64 targets rarely fit the wargame's 10 km square;
so T is capped at ``--max-targets``, 16 by default, which lays out 4096 worlds of 64 UAVs;
``--max-targets 0`` gives T = N), when it would need more
memory than ``--memory-mib`` allows (estimated from the protocol's frame cap,
:func:`acs_bridge.limits.frame_bytes_cap`), when its frame is over that cap, or when it runs
out of memory. Exit status: 0 when the grid ran (skipped cases included), 1 on a failure, 2
for a bad command line.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from acs_bridge.limits import frame_bytes_cap
from acs_bridge.messages import Command
from acs_bridge.stepper import Stepper
from acs_bridge.validate import read_frame
from bench import environment
from bench.kernel_bench import SEED, WORLDS, engine_and_command
from bench.scaling_report import format_report, write_plot
from bench.timing import timings_us
from launch.atomic import write_json_atomic
from launch.cli import command_parser, non_negative_int, positive_float, positive_int
from sim_server.config import ScenarioError
from sim_server.engine import AcsEngine
from sim_server.kernels.step import warm_up
from sim_server.tuning import keep_freed_memory

AGENTS = (3, 4, 16, 64)
"""N of the default grid (K is :data:`bench.kernel_bench.WORLDS`)."""
KERNEL = "numba"
"""The kernel of every timed engine but the optional numpy one."""
PHASES = ("engine", "stepper", "encode", "decode")
"""The timed phases of a case; ``numpy_engine`` is added with ``--numpy``."""
TICK = ("stepper", "encode", "decode")
"""The phases of one full in-process tick."""
LEAST_CALLS = 3
"""Timed calls per phase at least, whatever the budget."""
DEFAULT_MAX_TARGETS = 16
"""Targets per world at most: 64 UAV starts and 64 targets cannot be laid out in most worlds
of the wargame's 10 km square (starts must keep 2 km from every target)."""
MEMORY_FACTOR = 5
"""Estimated peak memory of a case over its frame cap (which is twice the frame's arrays):
measured, above the interpreter's 180 MiB, 3.0 at K = 4096, N = 16 (270 MiB, 86 MiB cap) and
4.1 at K = 4096, N = 64 with 16 targets (1.85 GiB, 455 MiB cap: the engine's N x N arrays)."""
FORMAT = 1
"""Version of the JSON document."""


@dataclasses.dataclass(frozen=True)
class Grid:
    """What to measure: the K and N values, the budget per case and the options."""

    worlds: tuple[int, ...] = WORLDS
    """K values."""
    agents: tuple[int, ...] = AGENTS
    """N values."""
    budget_s: float = 1.0
    """Seconds of timed calls per case, shared by its phases."""
    numpy: bool = False
    """Also time the numpy reference kernel's step."""
    max_targets: int | None = DEFAULT_MAX_TARGETS
    """Targets per world at most (None: T = N, the wargame's rule)."""
    memory_mib: float | None = None
    """Skip a case estimated to need more (None: half the memory free at the start)."""

    def targets(self, agents: int) -> int | None:
        """The target count of an N-UAV case (None: the wargame's own, N)."""
        return None if self.max_targets is None else min(agents, self.max_targets)


class CannotMeasureError(Exception):
    """A case that cannot be measured here, with the reason."""


def free_mib() -> float:
    """Physical memory free now, MiB (0 where the OS does not say)."""
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (ValueError, OSError):
        return 0.0


def load_average() -> list[float]:
    """The 1, 5 and 15 minute load averages, rounded."""
    return [round(x, 2) for x in os.getloadavg()]


def build(kernel: str, worlds: int, agents: int, targets: int | None
          ) -> tuple[AcsEngine, np.ndarray, np.ndarray]:
    """:func:`bench.kernel_bench.engine_and_command`; a scenario that cannot be laid out in
    every world raises :class:`CannotMeasureError`."""
    try:
        return engine_and_command(kernel, worlds, agents, targets)
    except ScenarioError as exc:
        raise CannotMeasureError(f"scenario cannot be laid out: {exc}") from None


def frame_cap(worlds: int, agents: int, targets: int | None) -> int:
    """The protocol's frame cap of a K x N case, from a 1-world engine of the same N."""
    engine, _, _ = build(KERNEL, 1, agents, targets)
    return frame_bytes_cap(dataclasses.replace(engine.info, n_worlds=worlds))


def check_memory(cap: int, limit_mib: float) -> None:
    """Raise :class:`CannotMeasureError` when a case of frame cap ``cap`` would need more
    than ``limit_mib``."""
    need = MEMORY_FACTOR * cap / 2**20
    if need > limit_mib:
        raise CannotMeasureError(f"needs about {_mib(need)} MiB ({MEMORY_FACTOR} x the frame "
                                 f"cap of {_mib(cap / 2**20)} MiB), over the limit of "
                                 f"{_mib(limit_mib)} MiB (--memory-mib)")


def _mib(value: float) -> str:
    return f"{value:,.0f}" if value >= 10 else f"{value:.2g}"


def summary(times_us: list[float], agent_steps: int) -> dict[str, float]:
    """Fastest and median µs of single calls, and the same per agent-step in ns."""
    fastest, median = min(times_us), statistics.median(times_us)
    return {"min_us": round(fastest, 2), "median_us": round(median, 2), "calls": len(times_us),
            "min_ns_per_agent_step": round(fastest * 1e3 / agent_steps, 2),
            "median_ns_per_agent_step": round(median * 1e3 / agent_steps, 2)}


def steady(stepper: Stepper) -> Callable[[], None]:
    """What runs untimed before each call: a reset of ``stepper`` (and its engine, seed
    :data:`SEED`) once an episode ended, so that the timed step is never an auto-reset."""
    def before() -> None:
        if stepper.engine.worlds.done.any():
            stepper.reset(SEED)
    return before


def time_phases(worlds: int, agents: int, targets: int | None, share_s: float
                ) -> tuple[dict[str, list[float]], int]:
    """µs of single calls of each phase of :data:`PHASES`, and the frame's bytes."""
    engine, velocity, direction = build(KERNEL, worlds, agents, targets)
    stepper, info = Stepper(engine, "bench"), engine.info
    before = steady(stepper)
    v32, d32 = velocity.astype(np.float32), direction.astype(np.float32)  # as clients send

    def tick() -> None:
        stepper.step(Command("bench", stepper.tick, info.agents, v32, d32))

    times = {"engine": timings_us(lambda: engine.step(velocity, direction), share_s,
                                  LEAST_CALLS, before),
             "stepper": timings_us(tick, share_s, LEAST_CALLS, before)}
    frame, cap = stepper.latest, frame_bytes_cap(info)
    payload = frame.to_bytes()
    if len(payload) > cap:
        raise CannotMeasureError(f"frame of {len(payload):,} bytes is over the protocol's "
                                 f"cap of {cap:,}")
    times["encode"] = timings_us(frame.to_bytes, share_s, LEAST_CALLS)
    times["decode"] = timings_us(lambda: read_frame(payload, info, cap), share_s, LEAST_CALLS)
    return times, len(payload)


def time_numpy(worlds: int, agents: int, targets: int | None, share_s: float) -> list[float]:
    """µs of single steps of the numpy reference kernel on the same case."""
    engine, velocity, direction = build("numpy", worlds, agents, targets)
    before = steady(Stepper(engine, "bench"))
    return timings_us(lambda: engine.step(velocity, direction), share_s, LEAST_CALLS, before)


def measure_case(worlds: int, agents: int, grid: Grid, limit_mib: float) -> dict[str, Any]:
    """One K x N case: per-phase summaries, the full tick and the frame; or why it was skipped."""
    targets = grid.targets(agents)
    out: dict[str, Any] = {"worlds": worlds, "agents": agents, "uavs": worlds * agents,
                           "targets": agents if targets is None else targets, "skipped": None}
    share = grid.budget_s / (len(PHASES) + grid.numpy)
    try:
        out["frame_cap_bytes"] = cap = frame_cap(worlds, agents, targets)
        check_memory(cap, limit_mib)
        times, out["frame_bytes"] = time_phases(worlds, agents, targets, share)
        if grid.numpy:
            times["numpy_engine"] = time_numpy(worlds, agents, targets, share)
    except CannotMeasureError as exc:
        out["skipped"] = str(exc)
        return out
    except MemoryError:
        out["skipped"] = "out of memory"
        return out
    out["phases"] = {name: summary(t, worlds * agents) for name, t in times.items()}
    out["tick"] = full_tick(out["phases"], worlds * agents)
    return out


def full_tick(phases: dict[str, dict[str, float]], agent_steps: int) -> dict[str, float]:
    """The full in-process tick (:data:`TICK`): µs, ns per agent-step, agent-steps per second."""
    fastest = sum(phases[p]["min_us"] for p in TICK)
    median = sum(phases[p]["median_us"] for p in TICK)
    return {"min_us": round(fastest, 2), "median_us": round(median, 2),
            "min_ns_per_agent_step": round(fastest * 1e3 / agent_steps, 2),
            "median_ns_per_agent_step": round(median * 1e3 / agent_steps, 2),
            "agent_steps_per_s": round(agent_steps / fastest * 1e6)}


def run_grid(grid: Grid, command: list[str]) -> dict[str, Any]:
    """Measure every case of ``grid`` (progress on stderr); the JSON document of the run,
    which records ``command`` as the command line that ran it."""
    keep_freed_memory()  # as acs-server does for large batches
    limit = grid.memory_mib or free_mib() / 2 or float("inf")  # inf: the OS does not say
    machine, start_load, started = environment.machine(), load_average(), time.perf_counter()
    compiled = warm_up().line()
    _progress(compiled)
    cases = []
    for worlds in grid.worlds:
        for agents in grid.agents:
            begin = time.perf_counter()
            case = measure_case(worlds, agents, grid, limit)
            _progress(f"K={worlds} N={agents}: " + (f"skipped: {case['skipped']}"
                      if case["skipped"] else f"{case['tick']['min_ns_per_agent_step']:,.0f} "
                      f"ns per agent-step ({time.perf_counter() - begin:.1f} s)"))
            cases.append(case)
    return {
        "tool": "scaling_bench", "format": FORMAT,
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "command": command,
        "machine": machine, "versions": environment.versions(),
        "load_average": {"start": start_load, "end": load_average()},
        "wall_s": round(time.perf_counter() - started, 1), "compile": compiled,
        "scenario": "wargame", "kernel": KERNEL, "seed": SEED, "budget_s": grid.budget_s,
        "numpy": grid.numpy, "max_targets": grid.max_targets,
        "memory_limit_mib": None if limit == float("inf") else round(limit),
        "worlds": list(grid.worlds), "agents": list(grid.agents), "cases": cases,
        "skipped": [{"worlds": c["worlds"], "agents": c["agents"], "reason": c["skipped"]}
                    for c in cases if c["skipped"]],
    }


def _progress(line: str) -> None:
    print(f"scaling_bench: {line}", file=sys.stderr, flush=True)


def check_output(parser: argparse.ArgumentParser, flag: str, path: Path | None) -> None:
    """Exit through ``parser`` (status 2) when ``path`` cannot be written as a file."""
    if path is None:
        return
    parent = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        parser.error(f"{flag} {path} is a directory, not a file path")
    if not parent.is_dir():
        parser.error(f"{flag} {path}: folder {parent} does not exist")


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m bench.scaling_bench``."""
    p = command_parser("python -m bench.scaling_bench", __doc__)
    p.add_argument("--worlds", type=positive_int, nargs="+", default=list(WORLDS),
                   help="K values (default %(default)s)")
    p.add_argument("--agents", type=positive_int, nargs="+", default=list(AGENTS),
                   help="N values (default %(default)s)")
    p.add_argument("--budget", type=positive_float, default=1.0,
                   help="seconds of timed calls per case, shared by its phases "
                   "(default %(default)s)")
    p.add_argument("--numpy", action="store_true",
                   help="also time the numpy reference kernel's step")
    p.add_argument("--max-targets", type=non_negative_int, default=DEFAULT_MAX_TARGETS, metavar="T",
                   help="at most T targets per world (default %(default)s; 0: T = N, the "
                   "wargame's rule, which cannot lay out 64 UAVs in most worlds)")
    p.add_argument("--memory-mib", type=positive_float, default=None,
                   help="skip a case estimated to need more memory (default: half the "
                   "memory free at the start)")
    p.add_argument("--out", type=Path, default=None, metavar="PATH",
                   help="write the results to PATH as JSON (atomically)")
    p.add_argument("--plot", type=Path, default=None, metavar="PATH",
                   help="write the log-log plot to PATH as PNG (atomically)")
    return p


def main(argv: list[str] | None = None) -> int:
    """Measure the grid, print the tables and write the JSON and the plot; the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    check_output(parser, "--out", args.out)
    check_output(parser, "--plot", args.plot)
    grid = Grid(tuple(args.worlds), tuple(args.agents), args.budget, args.numpy,
                args.max_targets or None, args.memory_mib)
    try:
        doc = run_grid(grid, ["python", "-m", "bench.scaling_bench",
                              *(sys.argv[1:] if argv is None else argv)])
        if args.out is not None:
            write_json_atomic(args.out, doc)
        if args.plot is not None:
            write_plot(doc, args.plot)
    except Exception as exc:  # a failed run says what failed, with a non-zero status
        print(f"scaling_bench: failed: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    print(format_report(doc, PHASES))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
