"""Frames through Zenoh shared memory or over the link, side by side, between two processes.

    python -m bench.shm_bench                       # 1.55 MB and 2.5 KB frames, 2 s each
    python -m bench.shm_bench --seconds 1 --sizes 1550000

The frame side (``--serve``, a child process) opens a router-mode session like the server;
this process opens a client-mode session like :class:`acs_bridge.client.Client` and sends
8-byte pings (:class:`bench.pingpong.Pinger`, Zenoh's FIFO receive pattern); every ping is
answered with a fresh frame-sized payload whose first 8 bytes are the ping's sequence number,
which the client copies out of Zenoh (``to_bytes()``) as the gateway does. Modes:

- ``tcp``: shared memory off on both sessions (``transport/shared_memory/enabled:false``):
  the network path, what a peer on another host gets;
- ``implicit``: Zenoh's defaults and a plain ``put(bytes)``: the gateway today (Zenoh copies
  payloads of 3 KB or more into its own shared-memory pool once that is up);
- ``explicit``: Zenoh's defaults and :class:`acs_bridge.shm_frames.FramePublisher`;
- ``forced``: the same with the threshold at 1 byte (shows what small payloads would cost).

Printed per size and mode: round trips per second, median round trip, the frame side's
median and 90th-percentile ``put`` time (the copy into shared memory included), how many of
a few checked frames arrived in shared memory, and how many frames found the pool full (and
went as plain bytes). Nothing is asserted about the figures.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass
from importlib import metadata

import zenoh

from acs_bridge.session import free_loopback_endpoint, open_router
from acs_bridge.shm_frames import (
    SHM_ENABLED_KEY,
    SHM_THRESHOLD,
    FramePublisher,
    came_through_shm,
)
from acs_bridge.zenoh_config import ZenohOptions, add_zenoh_arguments, zenoh_options
from bench.pingpong import PING_KEY, PONG_KEY, Pinger
from bench.timing import Timed, run_for
from launch.cli import command_parser
from launch.procs import Child, module

MODES = ("tcp", "implicit", "explicit", "forced")
"""How frames travel, see the module docstring."""
DEFAULT_MODES = {1_550_000: ("tcp", "implicit", "explicit"),
                 2_500: ("tcp", "implicit", "explicit", "forced")}
"""Modes measured per default size (``forced`` only where it differs from ``explicit``)."""
REPORT_SEQ = 2**64 - 2
"""A ping with this sequence number makes the frame side print its put times."""
RESET_SEQ = 2**64 - 3
"""A ping with this sequence number makes the frame side forget its put times (warm-up)."""
WARMUP = 30
"""Round trips before the timed window (Zenoh's own pool starts lazily)."""
CHECKED = 20
"""Round trips whose frames are checked for having come through shared memory."""
TIMEOUT_S = 20.0
"""How long one round trip (or the frame side's start) may take."""


def mode_options(mode: str, base: ZenohOptions) -> ZenohOptions:
    """``base`` with shared memory turned off for ``tcp``, unchanged otherwise."""
    if mode != "tcp":
        return base
    return ZenohOptions(base.file, (*base.overrides, (SHM_ENABLED_KEY, "false")))


def _publisher(session: zenoh.Session, mode: str) -> FramePublisher | zenoh.Publisher:
    pub = session.declare_publisher(PONG_KEY, congestion_control=zenoh.CongestionControl.BLOCK)
    if mode in ("tcp", "implicit"):
        return pub
    return FramePublisher(pub, threshold=1 if mode == "forced" else SHM_THRESHOLD)


def _report(put_ns: list[int], pub: FramePublisher | zenoh.Publisher) -> None:
    pool = getattr(pub, "pool", None)
    us = sorted(t / 1000 for t in put_ns) or [0.0]
    print(json.dumps({"put_p50_us": statistics.median(us),
                      "put_p90_us": us[int(0.9 * (len(us) - 1))], "puts": len(put_ns),
                      "shared": getattr(pool, "shared", 0), "full": getattr(pool, "full", 0)}),
          flush=True)


def serve_frames(listen: str, size: int, mode: str, options: ZenohOptions) -> None:
    """Answer every ping with a ``size``-byte frame, forever (the parent terminates us)."""
    pad = bytes(size - 8)
    put_ns: list[int] = []
    with open_router(listen=listen, zenoh_options=options) as session:
        pub = _publisher(session, mode)
        sub = session.declare_subscriber(PING_KEY)
        print("ready", flush=True)
        while True:
            head = sub.recv().payload.to_bytes()[:8]
            seq = int.from_bytes(head, "little")
            if seq == RESET_SEQ:
                put_ns.clear()
            elif seq == REPORT_SEQ:
                _report(put_ns, pub)
            else:
                payload = head + pad  # a fresh frame each time, as Frame.to_bytes() gives
                start = time.perf_counter_ns()
                pub.put(payload)
                put_ns.append(time.perf_counter_ns() - start)


@dataclass(frozen=True)
class Result:
    """One size and mode, measured."""

    size: int
    mode: str
    timed: Timed
    put: dict
    """The frame side's report: ``put_p50_us``, ``put_p90_us``, ``puts``, ``shared``."""
    via_shm: int
    """Of :data:`CHECKED` frames, how many arrived in shared memory."""


def _checked(pinger: Pinger) -> int:
    """Round trips while a second subscriber notes whether each frame came through SHM."""
    seen: list[bool] = []
    extra = pinger.session.declare_subscriber(PONG_KEY, lambda s: seen.append(came_through_shm(s)))
    for _ in range(CHECKED):
        pinger.roundtrip()
    time.sleep(0.1)  # the extra callback runs on Zenoh's thread; let the last one land
    extra.undeclare()
    return sum(seen[-CHECKED:])


def measure(size: int, mode: str, seconds: float, base: ZenohOptions) -> Result:
    """Round trips of 8-byte pings answered by ``size``-byte frames travelling by ``mode``."""
    options = mode_options(mode, base)
    endpoint = free_loopback_endpoint()
    child = Child(module("bench.shm_bench", "--serve", "--listen", endpoint, "--size", str(size),
                         "--mode", mode, *options.argv()), stream="stdout",
                  other=subprocess.STDOUT)
    try:
        child.wait_line("ready", TIMEOUT_S)
        pinger = Pinger(endpoint, 8, timeout_s=TIMEOUT_S, options=options)
        try:
            pinger.connect()
            run_for(pinger.roundtrip, 0.0, warmup=WARMUP)
            pinger.session.put(PING_KEY, RESET_SEQ.to_bytes(8, "little"))
            timed = run_for(pinger.roundtrip, seconds, warmup=0, record=True)
            pinger.session.put(PING_KEY, REPORT_SEQ.to_bytes(8, "little"))
            put = json.loads(child.wait_line("put_p50_us", TIMEOUT_S))
            via_shm = _checked(pinger)
        finally:
            pinger.close()
    finally:
        child.stop()
    return Result(size, mode, timed, put, via_shm)


def _row(r: Result, base: Result | None) -> str:
    ratio = f"{r.timed.rate / base.timed.rate:5.2f}x" if base else "    -"
    put_ratio = (f"{base.put['put_p50_us'] / r.put['put_p50_us']:5.2f}x"
                 if base and r.put["put_p50_us"] else "    -")
    return (f"{r.size:>9} {r.mode:>9} {r.timed.rate:9.0f} {ratio} {r.timed.p50_us or 0:9.0f} "
            f"{r.put['put_p50_us']:9.1f} {r.put['put_p90_us']:9.1f} {put_ratio} "
            f"{r.via_shm:>4}/{CHECKED} {r.put['full']:>5}")


def print_table(results: list[Result]) -> None:
    """Figures per size and mode; ratios against ``implicit`` (the gateway today)."""
    print(f"{'bytes':>9} {'mode':>9} {'rt/s':>9} {'vs impl':>6} {'rt p50us':>9} "
          f"{'put p50us':>9} {'put p90us':>9} {'put gain':>6} {'shm':>7} {'full':>5}")
    for r in results:
        base = next((b for b in results if b.size == r.size and b.mode == "implicit"), None)
        print(_row(r, None if base is r else base))


def _load() -> str:
    return "load average " + ", ".join(f"{x:.2f}" for x in os.getloadavg())


def run(sizes: list[int], modes: list[str] | None, seconds: float, base: ZenohOptions
        ) -> list[Result]:
    """Measure every size in each of its modes, printing the load before and after."""
    print(f"eclipse-zenoh {metadata.version('eclipse-zenoh')}, "
          f"{os.cpu_count()} CPUs, {_load()}", flush=True)
    results = []
    for size in sizes:
        for mode in modes or DEFAULT_MODES.get(size, ("tcp", "implicit", "explicit")):
            results.append(measure(size, mode, seconds, base))
            print(f"  measured {size} B {mode}", flush=True)
    print(_load())
    print_table(results)
    return results


def build_parser() -> argparse.ArgumentParser:
    """The command line of the benchmark (and of its frame side, ``--serve``)."""
    p = command_parser("python -m bench.shm_bench", __doc__)
    p.add_argument("--seconds", type=float, default=2.0, help="timed window per measurement")
    p.add_argument("--sizes", default="1550000,2500", help="payload sizes, comma-separated")
    p.add_argument("--modes", default=None, help=f"comma-separated subset of {MODES}")
    p.add_argument("--serve", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--listen", help=argparse.SUPPRESS)
    p.add_argument("--size", type=int, help=argparse.SUPPRESS)
    p.add_argument("--mode", choices=MODES, help=argparse.SUPPRESS)
    add_zenoh_arguments(p)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point: the benchmark, or with ``--serve`` its frame side."""
    args = build_parser().parse_args(argv)
    options = zenoh_options(args)
    if args.serve:
        serve_frames(args.listen, args.size, args.mode, options)
        return 0
    modes = args.modes.split(",") if args.modes else None
    if modes and not set(modes) <= set(MODES):
        print(f"shm_bench: error: modes must be among {MODES}", file=sys.stderr)
        return 2
    run([int(s) for s in args.sizes.split(",")], modes, args.seconds, options)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
