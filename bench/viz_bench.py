"""Visualiser benchmark: lockstep with and without ``acs-viz`` attached, and its logging rate.

    python -m bench.viz_bench                       # about a minute on 2 cores
    python -m bench.viz_bench --quick --out /tmp/viz.json

One ``python -m apps.server`` child serves the 4-UAV wargame (one world); this process drives
it in lockstep with a fixed command. Each round has three phases of ``--seconds``: no
visualiser (nobody subscribes to ``monitor``, so the server does not even publish it); a bare
``monitor`` subscriber in a child process that reads nothing (the cost of the server
publishing the viewer copy, without any viewer work); and an ``acs-viz`` child recording to a
temporary .rrd. Then the
visualiser's own pipeline (decode + batch + Rerun logging to a file, flushed) is timed in
process on frames recorded from the server, at several batch sizes: the ticks per second it
can log. Prints a table and a markdown section; ``--out`` writes the figures.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import rerun as rr

from acs_bridge.client import Client
from acs_bridge.messages import RemoteInfo
from agents.viz.analytics import disable_rerun_analytics
from agents.viz.feed import MonitorFeed
from agents.viz.logger import RerunLogger
from agents.viz.recorder import Recorder
from bench.measure import AGENTS, SCENARIO, SEED, fixed_command
from bench.timing import run_for
from launch.cli import command_parser
from launch.procs import Child, module, running, start
from launch.stack import VISUALISER, ServerSpec, Stack

SIM = "vizbench"
"""Simulation id of the benchmark server."""
BATCH_SIZES = (1, 8, 64, 512)
"""Batch sizes of the in-process logging measurement."""
READY_TIMEOUT_S = 60.0
"""How long the visualiser may take to start and join."""


class BareSubscriber:
    """A child process subscribed to ``monitor`` with a small ring that it never reads."""

    def __init__(self, endpoint: str) -> None:
        self.popen = start(module("bench.viz_bench", "--bare-subscriber", endpoint),
                           stdout=subprocess.PIPE, text=True)
        if self.popen.stdout.readline().strip() != "ready":
            self.popen.kill()
            raise RuntimeError("the bare subscriber did not start")

    def stop(self) -> None:
        """SIGINT and wait."""
        self.popen.send_signal(signal.SIGINT)
        self.popen.wait(timeout=READY_TIMEOUT_S)


def bare_subscriber(endpoint: str) -> int:
    """Subscribe to the benchmark's ``monitor`` key, say ready, wait for SIGINT/SIGTERM."""
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    with MonitorFeed(SIM, connect=endpoint, capacity=16, timeout_s=READY_TIMEOUT_S):
        print("ready", flush=True)  # MonitorFeed answered info: the subscription is routed
        signal.sigwait({signal.SIGINT, signal.SIGTERM})
    return 0


class VizChild:
    """An ``acs-viz`` child recording to ``save``; its stderr is read by a thread."""

    def __init__(self, endpoint: str, save: Path, extra: tuple[str, ...] = ()) -> None:
        self.child = Child(Stack(SIM, endpoint=endpoint).client_command(
            VISUALISER, "--out", str(save), "--connect-timeout", str(READY_TIMEOUT_S), *extra),
            stream="stderr")
        self.popen = self.child.popen
        try:
            self.child.wait_line(lambda line: line.startswith("acs-viz: following"),
                                 READY_TIMEOUT_S)
        except AssertionError as exc:
            self.child.kill()
            raise RuntimeError(f"acs-viz did not join: {exc}") from None

    def stop(self) -> dict[str, int]:
        """SIGINT, wait for the flush; return the frames it logged and dropped."""
        self.popen.send_signal(signal.SIGINT)
        self.popen.wait(timeout=READY_TIMEOUT_S)
        while self.child.line(0.5) is not None:
            pass   # the rest of its stderr, up to the summary it prints on exit
        summary = next((x for x in self.child.seen if x.startswith("acs-viz: logged")), "")
        words = summary.split()
        if self.popen.returncode != 0 or len(words) < 3:
            raise RuntimeError(f"acs-viz failed: {self.child.seen}")
        dropped = summary.split(" dropped while behind")[0].rsplit(" ", 1)[-1]
        return {"logged": int(words[2]), "dropped": int(dropped)}


def lockstep_rounds(client: Client, endpoint: str, rounds: int, seconds: float,
                    folder: Path) -> dict[str, Any]:
    """Rounds of three phases (none, bare subscriber, acs-viz); steps/s of each."""
    velocity, direction = fixed_command(1)

    def step() -> None:
        client.step(velocity, direction)

    rates: dict[str, list[float]] = {"without": [], "bare_subscriber": [], "with": []}
    viz_counts = []
    for r in range(rounds):
        rates["without"].append(run_for(step, seconds, warmup=20).rate)
        bare = BareSubscriber(endpoint)
        try:
            rates["bare_subscriber"].append(run_for(step, seconds, warmup=20).rate)
        finally:
            bare.stop()
        viz = VizChild(endpoint, folder / f"round{r}.rrd")
        try:
            first_tick = client.latest.tick
            rates["with"].append(run_for(step, seconds, warmup=20).rate)
            published = client.latest.tick - first_tick + 1  # + the frame it joined at
        finally:
            counts = viz.stop()
        viz_counts.append({**counts, "published": published})
    median = {k: statistics.median(v) for k, v in rates.items()}
    return {"lockstep_steps_per_s_without_viz": median["without"],
            "lockstep_steps_per_s_bare_monitor_subscriber": median["bare_subscriber"],
            "lockstep_steps_per_s_with_viz": median["with"],
            "viz_slowdown_percent": 100.0 * (1.0 - median["with"] / median["without"]),
            "bare_subscriber_slowdown_percent":
                100.0 * (1.0 - median["bare_subscriber"] / median["without"]),
            "rounds": {**rates, "viz": viz_counts}}


def record_payloads(client: Client, count: int) -> list[bytes]:
    """Wire bytes of ``count`` consecutive frames of the driven server."""
    velocity, direction = fixed_command(1)
    return [client.step(velocity, direction).to_bytes() for _ in range(count)]


def logging_rate(info: RemoteInfo, payloads: list[bytes], batch: int, folder: Path) -> float:
    """Ticks/s of decode + batch + Rerun logging to a file (flushed), ``batch`` frames a time."""
    rec = rr.RecordingStream("acs-viz-bench")
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    rec.set_sinks(rr.FileSink(folder / f"logging-{batch}.rrd"))
    recorder = Recorder(info, RerunLogger(rec), max_batch=batch)
    start = time.perf_counter()
    for i in range(0, len(payloads), batch):
        recorder.ingest(recorder.decode(payloads[i:i + batch]))
    recorder.close()
    return len(payloads) / (time.perf_counter() - start)


def measure(args: argparse.Namespace, folder: Path) -> dict[str, Any]:
    """Every figure of one run."""
    stack = Stack(SIM)
    endpoint = stack.endpoint
    server = stack.server_command(ServerSpec(SCENARIO, AGENTS, seed=SEED))
    with running(server, stdout=subprocess.DEVNULL), Client(
            sim=SIM, connect=endpoint, agent="bench", timeout_s=READY_TIMEOUT_S) as client:
        client.reset(seed=SEED)
        figures = lockstep_rounds(client, endpoint, args.rounds, args.seconds, folder)
        payloads = record_payloads(client, args.frames)
        info = client.info
    figures["frame_bytes"] = len(payloads[-1])
    figures["viz_log_ticks_per_s"] = {
        str(b): logging_rate(info, payloads, b, folder) for b in BATCH_SIZES}
    return figures


def _list(values: list[float]) -> str:
    return ", ".join(f"{v:,.0f}" for v in values)


def markdown(doc: dict[str, Any]) -> str:
    """The ``## Visualiser`` section of docs/benchmarks.md for one run."""
    rounds = doc["rounds"]
    viz = ", ".join(f"{v['logged']}/{v['published']} logged ({v['dropped']} dropped)"
                    for v in rounds["viz"])
    rates = " | ".join(f"{v:,.0f}" for v in doc["viz_log_ticks_per_s"].values())
    sizes = " | ".join(doc["viz_log_ticks_per_s"])
    return "\n".join([
        f"Measured {doc['date']} on {doc['machine']['cores']} cores "
        f"({doc['machine']['platform']}) with `python -m bench.viz_bench` "
        f"({len(rounds['with'])} rounds of {doc['seconds']:g} s per phase).", "",
        "| lockstep, 4-UAV wargame, 1 world | steps/s (median) |", "|---|---:|",
        f"| without visualiser | {doc['lockstep_steps_per_s_without_viz']:,.0f} |",
        f"| a bare `monitor` subscriber (reads nothing) | "
        f"{doc['lockstep_steps_per_s_bare_monitor_subscriber']:,.0f} |",
        f"| with `acs-viz --out` attached | {doc['lockstep_steps_per_s_with_viz']:,.0f} |",
        f"| slowdown with `acs-viz` | {doc['viz_slowdown_percent']:.1f} % (goal: under 5 %) |",
        f"| slowdown with the bare subscriber | "
        f"{doc['bare_subscriber_slowdown_percent']:.1f} % |", "",
        f"Per round, steps/s without: {_list(rounds['without'])}; bare subscriber: "
        f"{_list(rounds['bare_subscriber'])}; with acs-viz: {_list(rounds['with'])}. "
        f"Frames the live visualiser logged of those published: {viz}.", "",
        f"Visualiser logging rate in process (decode + batch + Rerun to a file, flushed), "
        f"{doc['frames']} frames of {doc['frame_bytes']} bytes:", "",
        f"| batch size | {sizes} |", "|---|" + "---:|" * len(BATCH_SIZES),
        f"| ticks/s | {rates} |"])


def build_parser() -> argparse.ArgumentParser:
    """The command line of the benchmark."""
    p = command_parser("python -m bench.viz_bench", __doc__)
    p.add_argument("--seconds", type=float, default=5.0, help="length of each lockstep phase")
    p.add_argument("--rounds", type=int, default=3, help="without/with rounds")
    p.add_argument("--frames", type=int, default=4000, help="frames for the logging rate")
    p.add_argument("--quick", action="store_true", help="tiny run (1 round, 1 s, 300 frames)")
    p.add_argument("--out", type=Path, default=None, help="write the figures here")
    p.add_argument("--bare-subscriber", metavar="ENDPOINT", default=None,
                   help=argparse.SUPPRESS)  # internal: the bare-subscriber child
    return p


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark, print the figures and the markdown section."""
    args = build_parser().parse_args(argv)
    if args.bare_subscriber is not None:
        return bare_subscriber(args.bare_subscriber)
    if args.quick:
        args.seconds, args.rounds, args.frames = 1.0, 1, 300
    disable_rerun_analytics()
    with tempfile.TemporaryDirectory(prefix="viz-bench-") as folder:
        figures = measure(args, Path(folder))
    doc = {"tool": "viz_bench", "date": datetime.date.today().isoformat(),
           "machine": {"cores": os.cpu_count(), "platform": platform.platform()},
           "seconds": args.seconds, "frames": args.frames, **figures}
    print(json.dumps({k: v for k, v in doc.items() if k != "rounds"}, indent=2))
    print()
    print(markdown(doc))
    if args.out is not None:
        args.out.write_text(json.dumps(doc, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
