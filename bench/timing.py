"""Timed loops of the benchmarks (child processes come from :mod:`launch.procs`)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class Timed:
    """The outcome of a timed loop."""

    iterations: int
    """How many times the body ran inside the timed window."""
    seconds: float
    """Wall-clock length of the timed window."""
    latencies_us: tuple[float, ...] = ()
    """Per-iteration wall time in microseconds, when recorded."""

    @property
    def rate(self) -> float:
        """Iterations per second."""
        return self.iterations / self.seconds if self.seconds > 0 else 0.0

    @property
    def p50_us(self) -> float | None:
        """Median iteration time in microseconds, if latencies were recorded."""
        if not self.latencies_us:
            return None
        ordered = sorted(self.latencies_us)
        return ordered[len(ordered) // 2]


def run_for(body: Callable[[], object], seconds: float, warmup: int = 3,
            record: bool = False) -> Timed:
    """Run ``body`` ``warmup`` times untimed, then until ``seconds`` have passed (once at least)."""
    for _ in range(warmup):
        body()
    clock = time.perf_counter
    latencies: list[float] = []
    start = clock()
    end = start + seconds
    count = 0
    now = start
    while count == 0 or now < end:
        before = now
        body()
        now = clock()
        count += 1
        if record:
            latencies.append((now - before) * 1e6)
    return Timed(count, now - start, tuple(latencies))


def timings_us(body: Callable[[], object], budget_s: float, least: int = 5,
               before: Callable[[], object] | None = None) -> list[float]:
    """Microseconds of single calls of ``body`` (after one untimed call), for ``budget_s``
    seconds and at least ``least`` calls; ``before``, when given, runs untimed before each
    call (to keep the state steady, e.g. a reset before an episode would end)."""
    prepare = before or (lambda: None)
    prepare()
    body()
    clock = time.perf_counter
    times: list[float] = []
    end = clock() + budget_s
    while len(times) < least or clock() < end:
        prepare()
        start = clock()
        body()
        times.append((clock() - start) * 1e6)
    return times
