"""Flood benchmark: the lockstep rate and the server's memory with and without a process
flooding the server as one allowed identity could, side by side in one run.

    python -m bench.flood_bench                    # history, then commands: 15 s each way
    python -m bench.flood_bench --kinds history --seconds 30 --sessions 8 --out flood.json

A lockstep server (the 3-UAV wargame, one world) is stepped by one client (agent ``alpha``)
for ``--seconds`` with nothing else running, then again while a flooder process (``--flood``,
the same module) floods it on ``--sessions`` Zenoh sessions with ``--concurrent`` threads each:

- ``history``: full-range ``history`` queries kept in flight (an observer identity);
- ``commands``: stale commands for tick 0 put on ``cmd/bravo`` as fast as they go (an agent
  identity that owns no UAV, on its own key).

Per kind, both rates and their ratio, what the flooder sent or was sent, and the server's
resident memory are printed; the goal is a rate within 10 % of the quiet one and memory
within 50 MB.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from pathlib import Path

import msgpack
import numpy as np

from acs_bridge import keys
from acs_bridge.client import Client
from acs_bridge.messages import Command
from acs_bridge.session import free_loopback_endpoint, open_client
from bench.measure import fixed_command
from launch.atomic import write_json_atomic
from launch.cli import command_parser, positive_float, positive_int
from launch.procs import Child
from launch.stack import ServerSpec, Stack

SIM = "flood"
GOAL_RATE = 0.9
"""The goal: the flooded lockstep rate is at least this share of the quiet one."""
GOAL_MEMORY_MB = 50.0
"""The goal: the server's memory grows by at most this much under the flood."""


def resident_mb(pid: int) -> float:
    """Resident memory of process ``pid`` in MB (Linux ``/proc``)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError(f"no VmRSS for process {pid}")


def steps_per_s(client: Client, seconds: float) -> float:
    """Lockstep steps a second of ``client`` over ``seconds``."""
    velocity, direction = fixed_command(1, 3)
    count, started = 0, time.perf_counter()
    while time.perf_counter() - started < seconds:
        client.step(velocity, direction)
        count += 1
    return count / (time.perf_counter() - started)


KINDS = ("history", "commands")
"""What a flooder floods, in the order they run."""


def flood(kind: str, connect: str, sessions: int, concurrent: int) -> int:
    """Flood the server (``kind``, see the module's docs) from ``concurrent`` threads on each
    of ``sessions`` sessions until SIGTERM; then print ``bytes N count M`` (history: bytes
    sent to it and ``busy`` refusals; commands: bytes put and puts) and return 0."""
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    counts = {"bytes": 0, "count": 0}

    def ask(session) -> None:
        while not stop.is_set():
            for reply in session.get(keys.history(SIM), timeout=10.0):
                if reply.ok is not None:
                    counts["bytes"] += len(reply.ok.payload)
                elif msgpack.unpackb(reply.err.payload.to_bytes()).get("code") == "busy":
                    counts["count"] += 1

    stale = Command("bravo", 0, ("uav_0", "uav_1", "uav_2"), np.full((1, 3), 20.0),
                    np.ones((1, 3, 3))).to_bytes(SIM)

    def put(session) -> None:
        publisher = session.declare_publisher(keys.command(SIM, "bravo"))
        while not stop.is_set():
            publisher.put(stale)
            counts["bytes"] += len(stale)
            counts["count"] += 1

    opened = [open_client(connect, 10.0) for _ in range(sessions)]
    work = ask if kind == "history" else put
    threads = [threading.Thread(target=work, args=(s,), daemon=True)
               for s in opened for _ in range(concurrent)]
    for thread in threads:
        thread.start()
    print("flooding", flush=True)
    stop.wait()
    print(f"bytes {counts['bytes']} count {counts['count']}", flush=True)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface of the benchmark."""
    p = command_parser("python -m bench.flood_bench", __doc__)
    p.add_argument("--kinds", default=",".join(KINDS),
                   help=f"comma-separated floods to measure, of {', '.join(KINDS)}")
    p.add_argument("--seconds", type=positive_float, default=15.0,
                   help="seconds of stepping measured each way")
    p.add_argument("--sessions", type=positive_int, default=4, help="flooding Zenoh sessions")
    p.add_argument("--concurrent", type=positive_int, default=4,
                   help="history queries in flight on each flooding session")
    p.add_argument("--out", type=Path, default=None, help="the figures as JSON (atomically)")
    p.add_argument("--flood", nargs=2, metavar=("KIND", "ENDPOINT"), default=None,
                   help=argparse.SUPPRESS)
    return p


def measure(kind: str, args: argparse.Namespace) -> dict[str, float | int | str]:
    """One kind's figures: a fresh server, stepped quiet and then flooded."""
    stack = Stack(SIM, endpoint=free_loopback_endpoint())
    with stack:
        server = stack.start_server(ServerSpec(worlds=1))
        with Client(sim=SIM, connect=stack.endpoint, agent="alpha") as pilot:
            pilot.fetch_latest()
            steps_per_s(pilot, 3.0)                 # warm up and fill some history
            quiet_mb = resident_mb(server.pid)
            quiet = steps_per_s(pilot, args.seconds)
            flooder = Child([sys.executable, "-m", "bench.flood_bench", "--flood", kind,
                             stack.endpoint, "--sessions", str(args.sessions),
                             "--concurrent", str(args.concurrent)], stream="stdout")
            flooder.wait_line("flooding")
            flooded = steps_per_s(pilot, args.seconds)
            flooded_mb = resident_mb(server.pid)
            flooder.stop()
            tally = flooder.wait_line("bytes ").split()
    return {"kind": kind, "quiet_steps_per_s": round(quiet, 1),
            "flooded_steps_per_s": round(flooded, 1), "ratio": round(flooded / quiet, 3),
            "flood_bytes_per_s": round(int(tally[1]) / args.seconds),
            "flood_count_per_s": round(int(tally[3]) / args.seconds),
            "server_mb_quiet": round(quiet_mb, 1), "server_mb_flooded": round(flooded_mb, 1),
            "sessions": args.sessions, "concurrent": args.concurrent}


def main(argv: list[str] | None = None) -> int:
    """Entry point of the benchmark."""
    args = build_parser().parse_args(argv)
    if args.flood is not None:
        return flood(args.flood[0], args.flood[1], args.sessions, args.concurrent)
    kinds = [k for k in args.kinds.split(",") if k]
    if unknown := sorted(set(kinds) - set(KINDS)):
        print(f"flood_bench: error: --kinds {unknown}: not among {', '.join(KINDS)}",
              file=sys.stderr)
        return 2
    results = []
    for kind in kinds:
        got = measure(kind, args)
        results.append(got)
        what = ("sent the flooder", "refused busy") if kind == "history" else \
            ("put by the flooder", "puts")
        print(f"{kind}: lockstep steps/s quiet {got['quiet_steps_per_s']}, flooded "
              f"{got['flooded_steps_per_s']}: ratio {got['ratio']:.2f} (goal >= {GOAL_RATE}); "
              f"{got['flood_bytes_per_s'] / 2**20:.1f} MB/s {what[0]}, "
              f"{got['flood_count_per_s']}/s {what[1]}; server memory "
              f"{got['server_mb_quiet']:.0f} -> {got['server_mb_flooded']:.0f} MB "
              f"(goal: at most +{GOAL_MEMORY_MB:.0f})", flush=True)
    if args.out is not None:
        write_json_atomic(args.out, {"runs": results})
    return 0


if __name__ == "__main__":
    sys.exit(main())
