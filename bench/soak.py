"""Soak benchmark: memory of every process and the tick rate over a long run.

    python -m bench.soak --minutes 10 --worlds 256            # greedy agent, evaluator, viz
    python -m bench.soak --minutes 10 --worlds 256 --trainer  # training agent, trainer, viz

Starts a lockstep server of K worlds, an agent, a consumer of the frames and ``acs-viz``
recording to a temporary file, all as separate processes on a fresh loopback endpoint. The
consumer is the evaluator (no episode limit), or with ``--trainer`` the trainer (replay buffer
of ``--buffer-size`` transitions) with the agent in ``--train`` mode flying its weights.
Every ``--interval`` seconds it samples each process's resident memory (``/proc/PID/status``),
the server's tick (its ``latest`` frame), the load average and, with ``--trainer``, the
transitions the trainer has stored (its progress lines).

At the end it prints, per process, the memory slope in MB/min (least squares over the
samples after ``--warmup`` seconds; for the trainer, after its replay buffer has filled, since
a preallocated buffer's pages are touched as it fills; goal: under 1 MB/min), the slope of
its per-minute minimum (the floor it comes back to: a leak raises it, the live data of a
backlog, such as the visualiser's ring and batch while it catches up, does not), and the
tick rate per minute, and writes everything as JSON with ``--out``. Exits 1 if a process died
during the run (or the trainer's buffer never filled, so its slope means nothing).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import subprocess
import sys
import tempfile
import time
from itertools import pairwise
from pathlib import Path
from typing import Any

import numpy as np

from acs_bridge import keys
from acs_bridge.messages import frame_from_bytes
from acs_bridge.session import free_loopback_endpoint, open_client
from launch.atomic import write_json_atomic
from launch.cli import command_parser
from launch.procs import Child, running
from launch.stack import AGENT, EVALUATOR, TRAINER, VISUALISER, ServerSpec, Stack

SIM = "soak"
GOAL_MB_PER_MIN = 1.0
"""The goal for every process's memory slope."""
DEFAULT_BUFFER = 2_000_000
"""Trainer replay buffer (transitions) of ``--trainer``: at K = 256 and the ~130 ticks/s
measured with the training agent it fills in about a minute of flying (the agent waits some
20 s for the first weights), so most of a 10-minute run is past it."""


def rss_mb(pid: int) -> float | None:
    """Resident memory of ``pid`` in MB, or None if it is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        return None
    return None


def slope_mb_per_min(times_s: list[float], values: list[float]) -> float:
    """Least-squares slope of ``values`` over ``times_s``, per minute."""
    if len(times_s) < 2:
        return float("nan")
    return float(np.polyfit(np.asarray(times_s) / 60.0, np.asarray(values), 1)[0])


def commands(args: argparse.Namespace, endpoint: str, folder: Path) -> dict[str, list[str]]:
    """The command line of every process of the run, by name (the consumer last but viz)."""
    stack = Stack(SIM, endpoint=endpoint)
    quiet = ("--log-level", "WARNING")
    out = {"server": stack.server_command(ServerSpec(agents=3, worlds=args.worlds))}
    if args.trainer:
        out["agent"] = stack.client_command(AGENT, *quiet, "--train", "--idle-timeout", "600")
        out["trainer"] = stack.client_command(TRAINER, *quiet, "--out", str(folder / "train"),
                                "--set", "batch_size=64", "--set", "warmup_steps=1000",
                                "--set", f"buffer_size={args.buffer_size}",
                                "--checkpoint-every", "120", "--idle-timeout", "600")
    else:
        out["agent"] = stack.client_command(AGENT, *quiet, "--idle-timeout", "600")
        out["evaluator"] = stack.client_command(EVALUATOR, *quiet, "--idle-timeout", "600",
                                                "--out", str(folder / "eval.json"))
    out["viz"] = stack.client_command(VISUALISER, *quiet, "--out", str(folder / "soak.rrd"))
    return out


def server_tick(session: Any) -> int | None:
    """The tick of the server's latest frame, or None if it did not answer."""
    for reply in session.get(keys.latest(SIM), timeout=5.0):
        if reply.ok is not None:
            return frame_from_bytes(reply.ok.payload.to_bytes()).tick
    return None


def stored_transitions(trainer: Child, last: int | None) -> int | None:
    """The trainer's stored transitions from the progress lines it printed since the last
    call (``last`` if none came)."""
    while (line := trainer.line(0.0)) is not None:
        with contextlib.suppress(ValueError, AttributeError):
            last = int(json.loads(line).get("transitions", last))
    return last


def sample(args: argparse.Namespace, procs: dict[str, subprocess.Popen], session: Any,
           trainer: Child | None) -> dict[str, Any]:
    """Memory, tick, load (and transitions) samples until the minutes are up or one dies."""
    start = time.monotonic()
    rows: list[dict[str, Any]] = []
    died: list[str] = []
    transitions = None
    while time.monotonic() - start < args.minutes * 60 and not died:
        time.sleep(args.interval)   # the sampling period itself: nothing to wait on
        row = {"t_s": round(time.monotonic() - start, 1), "tick": server_tick(session),
               "load1": round(os.getloadavg()[0], 2)}
        if trainer is not None:
            row["transitions"] = transitions = stored_transitions(trainer, transitions)
        for name, proc in procs.items():
            row[name] = rss_mb(proc.pid)
            if proc.poll() is not None:
                died.append(f"{name} (exit {proc.returncode})")
        rows.append(row)
        print(json.dumps(row), flush=True)
    return {"rows": rows, "died": died}


def floor_slope_mb_per_min(rows: list[dict[str, Any]], name: str, warmup_s: float) -> float:
    """Slope of ``name``'s per-minute minimum over the whole minutes after ``warmup_s`` (a
    last, partial minute of one or two samples would be no floor), MB/min (NaN: fewer than
    two whole minutes)."""
    end = max((r["t_s"] for r in rows), default=0.0)
    floors: dict[int, float] = {}
    for r in rows:
        minute = int(r["t_s"] // 60)
        if r["t_s"] >= warmup_s and r[name] is not None and 60.0 * (minute + 1) <= end:
            floors[minute] = min(floors.get(minute, r[name]), r[name])
    return slope_mb_per_min([60.0 * m for m in floors], list(floors.values()))


def buffer_full_s(rows: list[dict[str, Any]], buffer_size: int) -> float | None:
    """When the trainer's stored transitions first reached ``buffer_size`` (None: never)."""
    return next((r["t_s"] for r in rows if (r.get("transitions") or 0) >= buffer_size), None)


def rates_by_minute(rows: list[dict[str, Any]]) -> list[tuple[int, float]]:
    """(minute, ticks per second) for each minute of the run with a measured interval
    (intervals binned by where they end)."""
    ticks: dict[int, float] = {}
    seconds: dict[int, float] = {}
    for a, b in pairwise(rows):
        if a["tick"] is None or b["tick"] is None or b["t_s"] <= a["t_s"]:
            continue
        minute = int((b["t_s"] - 1e-9) // 60)
        ticks[minute] = ticks.get(minute, 0.0) + b["tick"] - a["tick"]
        seconds[minute] = seconds.get(minute, 0.0) + b["t_s"] - a["t_s"]
    return [(m, ticks[m] / seconds[m]) for m in sorted(ticks)]


def summarise(rows: list[dict[str, Any]], warmups_s: dict[str, float]) -> dict[str, Any]:
    """Memory slope per process (after its warm-up), tick rates per interval and minute."""
    slopes, floors = {}, {}
    for name, warmup in warmups_s.items():
        kept = [r for r in rows if r["t_s"] >= warmup and r[name] is not None]
        slopes[name] = slope_mb_per_min([r["t_s"] for r in kept], [r[name] for r in kept])
        floors[name] = floor_slope_mb_per_min(rows, name, warmup)
    rates = [(b["tick"] - a["tick"]) / (b["t_s"] - a["t_s"]) for a, b in pairwise(rows)
             if a["tick"] is not None and b["tick"] is not None and b["t_s"] > a["t_s"]]
    loads = [r["load1"] for r in rows]
    return {"slope_mb_per_min": slopes, "floor_slope_mb_per_min": floors,
            "warmup_s": warmups_s, "ticks_per_s": rates,
            "ticks_per_s_by_minute": rates_by_minute(rows),
            "load1_mean": float(np.mean(loads)) if loads else None}


def outputs(folder: Path) -> dict[str, Any]:
    """What the run left: the recording's size, the evaluator's episode counts."""
    out: dict[str, Any] = {"recording_mb": sum(f.stat().st_size for f in folder.glob("*.rrd*"))
                           / 1e6}
    with contextlib.suppress(OSError, ValueError):
        doc = json.loads((folder / "eval.json").read_text())
        out.update(episodes=doc["episodes"], per_episode=len(doc["per_episode"]),
                   per_episode_left_out=doc.get("per_episode_left_out"))
    return out


def report(args: argparse.Namespace, result: dict[str, Any], summary: dict[str, Any]) -> None:
    """Print the summary: the slope table, the tick rate per minute, the load."""
    consumer = "training agent, trainer" if args.trainer else "greedy agent, evaluator"
    print(f"\nsoak: {args.minutes:g} min, K={args.worlds} x 3 UAVs, {consumer}, acs-viz")
    print("| process | slope (MB/min) | floor slope (MB/min) | from (s) | RSS at end (MB) | "
          "goal < 1: slope, floor |\n|---|---:|---:|---:|---:|---|")
    last = result["rows"][-1] if result["rows"] else {}
    for name, slope in summary["slope_mb_per_min"].items():
        floor = summary["floor_slope_mb_per_min"][name]
        verdicts = ", ".join("PASS" if v < GOAL_MB_PER_MIN else "MISS" for v in (slope, floor))
        print(f"| {name} | {slope:.2f} | {floor:.2f} | {summary['warmup_s'][name]:g} | "
              f"{last.get(name) or float('nan'):.0f} | {verdicts} |")
    if args.trainer:
        full = result.get("buffer_full_s")
        print(f"trainer replay buffer: {args.buffer_size} transitions, "
              + (f"full at {full:g} s" if full is not None else "never full"))
    print(f"left: {json.dumps(result.get('outputs', {}))}")
    minutes = summary["ticks_per_s_by_minute"]
    if minutes:
        print("ticks/s per minute: " + ", ".join(f"[{m}] {r:.0f}" for m, r in minutes))
    if summary["load1_mean"] is not None:
        print(f"load average (1 min) over the run: mean {summary['load1_mean']:.1f} "
              f"on {os.cpu_count()} cores")


def main(argv: list[str] | None = None) -> int:
    """Run the soak, print the summary table; exit 1 if a process died."""
    p = command_parser("python -m bench.soak", __doc__)
    p.add_argument("--minutes", type=float, default=10.0)
    p.add_argument("--worlds", type=int, default=256, help="K batched worlds")
    p.add_argument("--interval", type=float, default=10.0, help="seconds between samples")
    p.add_argument("--warmup", type=float, default=60.0,
                   help="seconds left out of the slopes (start-up allocations)")
    p.add_argument("--trainer", action="store_true",
                   help="a trainer and a training agent instead of the evaluator")
    p.add_argument("--buffer-size", type=int, default=DEFAULT_BUFFER,
                   help="the trainer's replay buffer, transitions (--trainer)")
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    endpoint = free_loopback_endpoint()
    with tempfile.TemporaryDirectory() as tmp:
        with contextlib.ExitStack() as stack:
            procs: dict[str, subprocess.Popen] = {}
            trainer = None
            for name, command in commands(args, endpoint, Path(tmp)).items():
                if name == "trainer":
                    trainer = Child(command, stream="stdout", other=sys.stderr)
                    stack.callback(trainer.stop)
                    procs[name] = trainer.popen
                else:
                    procs[name] = stack.enter_context(running(command,
                                                              stdout=subprocess.DEVNULL))
            session = stack.enter_context(open_client(endpoint, timeout_s=30.0))
            result = sample(args, procs, session, trainer)
        result["outputs"] = outputs(Path(tmp))   # once every process has stopped
    warmups = dict.fromkeys(procs, args.warmup)
    if args.trainer:
        result["buffer_full_s"] = full = buffer_full_s(result["rows"], args.buffer_size)
        warmups["trainer"] = max(args.warmup, full if full is not None else float("inf"))
    summary = summarise(result["rows"], warmups)
    report(args, result, summary)
    if args.out is not None:
        write_json_atomic(args.out, {**vars(args), "out": str(args.out), **result,
                                      **summary})
    failed = result["died"] + (["trainer (replay buffer never full)"]
                               if args.trainer and result["buffer_full_s"] is None else [])
    if failed:
        print(f"soak: error: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
