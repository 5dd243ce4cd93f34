"""Engine step time, numpy reference against the compiled (numba) kernels, side by side.

    python -m bench.kernel_bench                 # K in 1, 16, 256, 1024, 4096 x N in 3, 4, 16
    python -m bench.kernel_bench --worlds 1024 --agents 4 --budget 2

Each case builds one :class:`~sim_server.engine.AcsEngine` per kernel on the wargame with N
UAVs (and N targets) in K worlds, resets both with the same seed and times
``engine.step`` under one fixed command: the fastest of many single steps (the machine this
was written on is shared, and the minimum is the figure least disturbed by other work), and
the median.
Also printed: the UAV geodesy of the same state (ENU -> ECEF -> lat/lon/alt through PROJ),
which both kernels compute the same way and which bounds the compiled step from below, and
the compiled step's agent-steps per second (K x N over its time). First the kernels' compile
(or cache load) time in this process.
"""

from __future__ import annotations

import dataclasses
import os
import statistics
import time

import numpy as np

from bench.timing import timings_us
from launch.cli import command_parser
from sim_server.config import Scenario, load_scenario
from sim_server.engine import AcsEngine
from sim_server.kernels.step import warm_up
from sim_server.tuning import keep_freed_memory

WORLDS = (1, 16, 256, 1024, 4096)
"""K of the default grid."""
AGENTS = (3, 4, 16)
"""N of the default grid."""
SEED = 7
"""Reset seed of every engine."""


def wargame(agents: int, targets: int | None = None) -> Scenario:
    """The wargame with ``agents`` UAVs and ``targets`` targets (None: as many as UAVs)."""
    scenario = load_scenario("wargame", agents=agents)
    if targets is None:
        return scenario
    return dataclasses.replace(scenario, target=dataclasses.replace(scenario.target,
                                                                    count=targets))


def engine_and_command(kernel: str, worlds: int, agents: int, targets: int | None = None
                       ) -> tuple[AcsEngine, np.ndarray, np.ndarray]:
    """A reset wargame engine of ``kernel`` (``targets`` as in :func:`wargame`) and a fixed
    command (hold speed 20 m/s, fly north-east)."""
    engine = AcsEngine(wargame(agents, targets), worlds, kernel=kernel)
    engine.reset(SEED)
    velocity = np.full((worlds, agents), 20.0)
    direction = np.broadcast_to(np.array([1.0, 1.0, 0.0]), (worlds, agents, 3)).copy()
    return engine, velocity, direction


def case(worlds: int, agents: int, budget_s: float) -> dict[str, float]:
    """Fastest and median microseconds per step of both kernels, and the fastest geodesy,
    for one K x N."""
    out: dict[str, float] = {}
    for kernel in ("numpy", "numba"):
        engine, velocity, direction = engine_and_command(kernel, worlds, agents)
        times = timings_us(lambda e=engine, v=velocity, d=direction: e.step(v, d), budget_s)
        out[kernel], out[f"{kernel}_median"] = min(times), statistics.median(times)
        if kernel == "numba":
            out["geodesy"] = min(timings_us(engine.worlds.uav_geodesy, budget_s / 2))
    return out


def main(argv: list[str] | None = None) -> int:
    """Print the table (markdown) for the grid or the given K and N."""
    p = command_parser("python -m bench.kernel_bench", __doc__)
    p.add_argument("--worlds", type=int, nargs="*", default=list(WORLDS))
    p.add_argument("--agents", type=int, nargs="*", default=list(AGENTS))
    p.add_argument("--budget", type=float, default=0.5,
                   help="seconds of timing per kernel and case")
    args = p.parse_args(argv)
    keep_freed_memory()  # as acs-server does for large batches
    print(warm_up().line())
    print(f"load average at start: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print("\nmicroseconds per step: fastest (median)\n")
    print("| K | N | numpy step | numba step | ratio | geodesy | numba agent-steps/s |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    start = time.perf_counter()
    for worlds in args.worlds:
        for agents in args.agents:
            t = case(worlds, agents, args.budget)
            print(f"| {worlds} | {agents} | {t['numpy']:,.0f} ({t['numpy_median']:,.0f}) "
                  f"| {t['numba']:,.0f} ({t['numba_median']:,.0f}) "
                  f"| {t['numpy'] / t['numba']:.1f} | {t['geodesy']:,.0f} "
                  f"| {worlds * agents / t['numba'] * 1e6:,.0f} |", flush=True)
    print(f"\nload average at end: {' '.join(f'{x:.2f}' for x in os.getloadavg())} "
          f"({time.perf_counter() - start:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
