"""Where a lockstep tick's time goes, in the real two-process loop, phase by phase.

    python -m bench.lockstep_budget                  # 3000 ticks, the scheduler places both
    python -m bench.lockstep_budget --cpus same      # server and client on one CPU
    python -m bench.lockstep_budget --cpus split --ticks 5000 --out budget.json

A ``python -m apps.server`` child (through :mod:`bench.traced_server`) serves the 4-UAV
wargame, one world; this process steps it with :class:`acs_bridge.client.Client` and a fixed
command. Both processes record ``time.monotonic()`` at the phase boundaries of
:data:`bench.tracing.PHASES` (command encoded, received by the server's Zenoh callback, taken
off the queue by the main thread, decoded, validated, ..., frame received, decoded, handed
over); the two timelines are merged tick by tick. Per phase the median and the mean are
printed, in microseconds, with the median tick, so a reader sees which part of a tick costs
what *in the loop* (hot-loop timings of the same functions, ``acs-bench``'s
``details.phases_us``, are several times smaller: the loop runs them with cold caches after
every wake-up). The wrapping costs about 0.3 µs per mark (16 per tick).

``--cpus`` places the two processes: ``any`` (the default, the scheduler decides), ``same``
(both on one CPU: on a VM a wake-up across virtual CPUs is expensive) or ``split`` (one CPU
each). The bare Zenoh ping-pong of ``acs-bench`` (the gateway's callback-and-queue receive
pattern, payload of a frame's size) is measured with the same placement, as the floor.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from typing import Any

import numpy as np

from acs_bridge.client import Client
from acs_bridge.session import free_loopback_endpoint
from bench.measure import (
    AGENTS,
    SCENARIO,
    SEED,
    STARTUP_TIMEOUT_S,
    fixed_command,
    frame_size,
    raw_pingpong,
)
from bench.placement import PLACEMENTS, placed
from bench.tracing import CLIENT_MARKS, PHASES, Tracer, load_marks, ticks
from launch.atomic import write_bytes_atomic
from launch.cli import command_parser, positive_int
from launch.procs import check_alive, module, running

WARMUP_TICKS = 300
"""Ticks stepped before the timed ones (imports, caches, Zenoh's first routes)."""


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m bench.lockstep_budget``."""
    p = command_parser("python -m bench.lockstep_budget", __doc__)
    p.add_argument("--ticks", type=positive_int, default=3000, help="timed ticks (3000)")
    p.add_argument("--worlds", type=positive_int, default=1,
                   help="K, worlds stepped together (default 1)")
    p.add_argument("--cpus", choices=PLACEMENTS, default="any",
                   help="where the server and the client run (default: any)")
    p.add_argument("--no-pingpong", action="store_true",
                   help="skip the bare Zenoh ping-pong with the same placement")
    p.add_argument("--out", metavar="PATH", help="also write the figures as JSON (atomically)")
    return p


def traced_loop(n_ticks: int, cpus: str, worlds: int = 1) -> tuple[np.ndarray, float]:
    """(per-tick mark times, timed-window seconds) of ``n_ticks`` lockstep ticks of
    ``worlds`` worlds."""
    endpoint = free_loopback_endpoint("tcp")
    with tempfile.TemporaryDirectory(prefix="acs-budget-") as folder, placed(cpus) as where:
        marks_path = os.path.join(folder, "server.npz")
        args = module("bench.traced_server", marks_path, "--listen", endpoint, "--sim", "budget",
                      "--scenario", SCENARIO, "--agents", str(AGENTS), "--seed", str(SEED),
                      "--worlds", str(worlds),
                      "--log-level", "WARNING")
        where.pin_server()
        with running(args, stdout=subprocess.DEVNULL) as proc:
            where.pin_client()
            tracer = Tracer()
            tracer.install(CLIENT_MARKS)  # before the client subscribes its callback
            try:
                client = _connect(endpoint, proc)
            except Exception:
                tracer.remove()
                raise
            try:
                velocity, direction = fixed_command(worlds)
                for _ in range(min(WARMUP_TICKS, n_ticks)):
                    client.step(velocity, direction)
                tracer.marks.clear()
                start = time.perf_counter()
                for _ in range(n_ticks):
                    client.step(velocity, direction)
                seconds = time.perf_counter() - start
            finally:
                tracer.remove()
                client.close()
        server_marks = load_marks(marks_path)
    window = [m for m in server_marks if m[1] >= tracer.marks[0][1]] if tracer.marks else []
    return ticks(window + tracer.marks), seconds


def _connect(endpoint: str, proc: subprocess.Popen) -> Client:
    try:
        client = Client(sim="budget", connect=endpoint, agent="budget",
                        timeout_s=STARTUP_TIMEOUT_S)
    except Exception:
        check_alive(proc, "traced sim_server")
        raise
    client.reset(seed=SEED)
    client.timeout_s = 20.0
    return client


def budget(rows: np.ndarray) -> list[dict[str, Any]]:
    """Per phase of :data:`PHASES`: its name and the median and mean microseconds."""
    spans = np.diff(rows, axis=1) * 1e6
    return [{"phase": label, "p50_us": float(np.median(spans[:, i])),
             "mean_us": float(spans[:, i].mean())}
            for i, (_, _, label) in enumerate(PHASES)]


def measure(args: argparse.Namespace) -> dict[str, Any]:
    """Every figure of one run, as the JSON document."""
    rows, seconds = traced_loop(args.ticks, args.cpus, args.worlds)
    if len(rows) < args.ticks // 2:
        raise RuntimeError(f"only {len(rows)} of {args.ticks} ticks had every mark in order")
    totals = (rows[:, -1] - rows[:, 0]) * 1e6
    doc: dict[str, Any] = {
        "cpus": args.cpus, "worlds": args.worlds, "ticks": args.ticks, "complete_ticks": len(rows),
        "steps_per_s": args.ticks / seconds, "tick_p50_us": float(np.median(totals)),
        "tick_mean_us": float(totals.mean()),
        "phases": budget(rows), "load_average": list(os.getloadavg()),
        "usable_cpus": len(os.sched_getaffinity(0)), "argv": sys.argv}
    if not args.no_pingpong:
        timed = raw_pingpong(frame_size(args.worlds), 2.0, pattern="queue",
                             placement=args.cpus)
        doc["pingpong_roundtrips_per_s"] = timed.rate
        doc["pingpong_p50_us"] = timed.p50_us
    return doc


def print_report(doc: dict[str, Any]) -> None:
    """The per-phase table and the totals, on stdout."""
    print(f"lockstep tick, {doc['worlds']} world(s) x {AGENTS} UAVs, CPUs: {doc['cpus']}, "
          f"{doc['complete_ticks']} ticks")
    print(f"{'phase':<52} {'p50 us':>8} {'mean us':>8}")
    for phase in doc["phases"]:
        print(f"{phase['phase']:<52} {phase['p50_us']:>8.1f} {phase['mean_us']:>8.1f}")
    print(f"{'tick (send to hand-over), p50':<52} {doc['tick_p50_us']:>8.1f}")
    print(f"{'lockstep steps/s (traced)':<52} {doc['steps_per_s']:>8.0f}")
    print(f"{'agent-steps/s (traced)':<52} {doc['steps_per_s'] * doc['worlds'] * AGENTS:>8.0f}")
    if "pingpong_roundtrips_per_s" in doc:
        print(f"{'bare Zenoh ping-pong round trips/s (p50 us)':<52} "
              f"{doc['pingpong_roundtrips_per_s']:>8.0f} ({doc['pingpong_p50_us']:.0f})")
    load = ", ".join(f"{x:.2f}" for x in doc["load_average"])
    print(f"load average at the end: {load}")


def main(argv: list[str] | None = None) -> int:
    """Entry point; 0 when measured, 1 when the measurement failed, 2 on a bad command line."""
    args = build_parser().parse_args(argv)
    try:
        doc = measure(args)
    except Exception as exc:
        print(f"lockstep_budget: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    if args.out:
        write_bytes_atomic(args.out, json.dumps(doc, indent=1).encode())
    print_report(doc)
    return 0


if __name__ == "__main__":
    sys.exit(main())
