"""History flood benchmark: the lockstep rate and the server's memory with and without a
process flooding the ``history`` queryable, side by side in one run.

    python -m bench.history_flood                          # 15 s each way, 4 flooding sessions
    python -m bench.history_flood --seconds 30 --sessions 8 --out flood.json

A lockstep server (the 3-UAV wargame, one world) is stepped by one client for ``--seconds``
with nothing else asking, then again while a flooder process (``--flood``, the same module)
keeps ``--concurrent`` full-range ``history`` queries in flight on each of ``--sessions``
Zenoh sessions, as an allowed observer identity could. Both rates, their ratio, the bytes the
flooder was sent, its ``busy`` refusals and the server's resident memory are printed; the goal
is a rate within 10 % of the quiet one and memory within 50 MB.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from pathlib import Path

import msgpack

from acs_bridge import keys
from acs_bridge.client import Client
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


def flood(connect: str, sessions: int, concurrent: int) -> int:
    """Keep ``concurrent`` full history queries in flight on each of ``sessions`` sessions
    until SIGTERM; then print ``sent BYTES busy COUNT`` and return 0."""
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    counts = {"sent": 0, "busy": 0}

    def ask(session) -> None:
        while not stop.is_set():
            for reply in session.get(keys.history(SIM), timeout=10.0):
                if reply.ok is not None:
                    counts["sent"] += len(reply.ok.payload)
                elif msgpack.unpackb(reply.err.payload.to_bytes()).get("code") == "busy":
                    counts["busy"] += 1

    opened = [open_client(connect, 10.0) for _ in range(sessions)]
    threads = [threading.Thread(target=ask, args=(s,), daemon=True)
               for s in opened for _ in range(concurrent)]
    for thread in threads:
        thread.start()
    print("flooding", flush=True)
    stop.wait()
    print(f"sent {counts['sent']} busy {counts['busy']}", flush=True)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface of the benchmark."""
    p = command_parser("python -m bench.history_flood", __doc__)
    p.add_argument("--seconds", type=positive_float, default=15.0,
                   help="seconds of stepping measured each way")
    p.add_argument("--sessions", type=positive_int, default=4, help="flooding Zenoh sessions")
    p.add_argument("--concurrent", type=positive_int, default=4,
                   help="history queries in flight on each flooding session")
    p.add_argument("--out", type=Path, default=None, help="the figures as JSON (atomically)")
    p.add_argument("--flood", metavar="ENDPOINT", default=None, help=argparse.SUPPRESS)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of the benchmark."""
    args = build_parser().parse_args(argv)
    if args.flood is not None:
        return flood(args.flood, args.sessions, args.concurrent)
    stack = Stack(SIM, endpoint=free_loopback_endpoint())
    with stack:
        server = stack.start_server(ServerSpec(worlds=1))
        with Client(sim=SIM, connect=stack.endpoint, agent="pilot") as pilot:
            pilot.fetch_latest()
            steps_per_s(pilot, 3.0)                 # warm up and fill some history
            quiet_mb = resident_mb(server.pid)
            quiet = steps_per_s(pilot, args.seconds)
            flooder = Child([sys.executable, "-m", "bench.history_flood", "--flood",
                             stack.endpoint, "--sessions", str(args.sessions),
                             "--concurrent", str(args.concurrent)], stream="stdout")
            flooder.wait_line("flooding")
            flooded = steps_per_s(pilot, args.seconds)
            flooded_mb = resident_mb(server.pid)
            flooder.stop()
            tally = flooder.wait_line("sent ").split()
    figures = {"quiet_steps_per_s": round(quiet, 1), "flooded_steps_per_s": round(flooded, 1),
               "ratio": round(flooded / quiet, 3), "flood_bytes_per_s":
               round(int(tally[1]) / args.seconds), "flood_busy": int(tally[3]),
               "server_mb_quiet": round(quiet_mb, 1), "server_mb_flooded": round(flooded_mb, 1),
               "sessions": args.sessions, "concurrent": args.concurrent}
    print(f"lockstep steps/s: quiet {quiet:.1f}, flooded {flooded:.1f}: ratio "
          f"{flooded / quiet:.2f} (goal >= {GOAL_RATE})")
    print(f"flooder sent {figures['flood_bytes_per_s'] / 2**20:.1f} MB/s, refused busy "
          f"{figures['flood_busy']} times; server memory {quiet_mb:.0f} -> {flooded_mb:.0f} MB "
          f"(goal: at most +{GOAL_MEMORY_MB:.0f})")
    if args.out is not None:
        write_json_atomic(args.out, figures)
    return 0


if __name__ == "__main__":
    sys.exit(main())
