"""Benchmark plumbing: free endpoints, child processes that are always cleaned up, timed loops."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

STOP_GRACE_S = 5.0
"""How long a child gets to exit after SIGTERM before it is killed."""


@contextmanager
def child(args: Sequence[str], quiet: bool = True) -> Iterator[subprocess.Popen]:
    """Run ``python args...`` for the duration of the block; terminate, then kill, on exit."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    out = subprocess.DEVNULL if quiet else None
    proc = subprocess.Popen([sys.executable, *args], stdout=out, stderr=None, env=env)
    try:
        yield proc
    finally:
        stop(proc)


def stop(proc: subprocess.Popen) -> None:
    """Terminate ``proc`` (SIGTERM), wait a little, then kill it if it is still there."""
    if proc.poll() is not None:
        return
    proc.terminate()
    try:
        proc.wait(timeout=STOP_GRACE_S)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def check_alive(proc: subprocess.Popen, what: str) -> None:
    """Raise ``RuntimeError`` if a child process has already exited."""
    code = proc.poll()
    if code is not None:
        raise RuntimeError(f"{what} exited early with status {code}")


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
