"""Stall benchmark: lockstep speed while one observer is SIGSTOPped, and what it recovers.

    python -m bench.stall_bench --stop 20                     # every observer kind in turn
    python -m bench.stall_bench --stop 20 --kinds evaluator,frame-key --out out.json

For each kind of observer, a fresh lockstep server (the 3-UAV wargame, one world) and the
greedy ``acs-agent`` run as separate processes with that observer attached:

- ``observer``: a bare observer client (:mod:`bench.observer_proc`), which writes every
  ``seq`` it got, so the check is exact: what it got plus what it reports lost is every frame;
- ``evaluator``, ``viz``, ``trainer``: ``acs-evaluator``, ``acs-viz`` and ``acs-trainer``
  (tiny settings), which report the frames they could not recover (``lost_frames`` in the
  evaluator's report and the trainer's last progress line, "not recoverable" in the
  visualiser's summary);
- ``frame-key``: a listen-only client of the lossless ``frame`` key, as the evaluator was in
  protocol version 1: it shows what a stalled subscriber of a BLOCK key does.

The server's rate (frames per second, from its ``latest`` frame's ``seq``) is measured for
``--warm`` seconds with the observer running, then for ``--stop`` seconds with it stopped;
after SIGCONT the agent is stopped, the observer gets time to catch up (until its CPU time
stops growing) and is then told to stop. One line per kind prints both rates side by side.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import zenoh

from acs_bridge import keys
from acs_bridge.messages import frame_from_bytes
from acs_bridge.session import open_client
from launch.atomic import write_json_atomic
from launch.cli import command_parser
from launch.procs import Child
from launch.stack import AGENT, EVALUATOR, READY_LINES, TRAINER, VISUALISER, ServerSpec, Stack

SIM = "stall"
KINDS = ("observer", "evaluator", "viz", "trainer", "frame-key")
"""Observer kinds, in the order they run."""
GOAL = 0.9
"""The goal: lockstep keeps at least this share of its rate."""
HOLD_S = 600.0
"""The server's command timeout: once the agent is stopped the server must not step on its
own (after 5 s, the default, it would) while the observer catches up, or the count of frames
published, read when the agent stopped, would fall short of what the observer got."""
TRAINER_SETS = ["--set", "batch_size=64", "--set", "warmup_steps=200", "--set",
                "buffer_size=5000"]


def latest_seq(session: zenoh.Session, sim: str = SIM) -> int | None:
    """``seq`` of the server's latest frame (None: no answer)."""
    for reply in session.get(keys.latest(sim), timeout=2.0):
        if reply.ok is not None:
            return frame_from_bytes(reply.ok.payload.to_bytes()).seq
    return None


def rates(session: zenoh.Session, seconds: float, sim: str = SIM) -> tuple[float, float]:
    """Frames per second the server published over ``seconds`` (sampled every 0.1 s), and
    the lowest rate of any whole second of it (a stall shows there)."""
    samples = [(time.monotonic(), latest_seq(session, sim))]
    while samples[-1][0] - samples[0][0] < seconds:
        time.sleep(0.1)  # a measuring interval, not a synchronisation
        samples.append((time.monotonic(), latest_seq(session, sim)))
    known = [(t, s) for t, s in samples if s is not None]
    if len(known) < 2:
        return 0.0, 0.0
    mean = (known[-1][1] - known[0][1]) / (known[-1][0] - known[0][0])
    per_second = []
    for i, (t0, s0) in enumerate(known):
        later = next(((t, s) for t, s in known[i + 1:] if t - t0 >= 1.0), None)
        if later is not None:
            per_second.append((later[1] - s0) / (later[0] - t0))
    return mean, min(per_second, default=mean)


def wait_flying(session: zenoh.Session, frames: int = 20, limit_s: float = 60.0,
                sim: str = SIM) -> None:
    """Wait until the server has published ``frames`` more frames (the agent is flying: on a
    loaded machine its start can take seconds); RuntimeError after ``limit_s``."""
    deadline = time.monotonic() + limit_s
    first = None
    while time.monotonic() < deadline:
        seq = latest_seq(session, sim)
        if seq is not None:
            first = seq if first is None else first
            if seq - first >= frames:
                return
        time.sleep(0.1)  # polling the server's progress
    raise RuntimeError(f"the agent did not fly {frames} frames within {limit_s:g} s")


def rate(session: zenoh.Session, seconds: float, sim: str = SIM) -> float:
    """Frames per second the server published over ``seconds``."""
    return rates(session, seconds, sim)[0]


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of ``pid`` (Linux ``/proc``)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def wait_idle(pid: int, quiet_s: float = 1.5, limit_s: float = 120.0) -> float:
    """Wait until ``pid`` has used no CPU for ``quiet_s`` (it caught up); seconds waited."""
    start = time.monotonic()
    used, since = cpu_seconds(pid), time.monotonic()
    while time.monotonic() - start < limit_s:
        time.sleep(0.25)
        now_used = cpu_seconds(pid)
        if now_used - used > 0.02:
            used, since = now_used, time.monotonic()
        elif time.monotonic() - since >= quiet_s:
            break
    return time.monotonic() - start


def observer_command(kind: str, endpoint: str, out: Path,
                     extra_args: tuple[str, ...] = ()) -> tuple[list[str], str]:
    """The observer's command line (``extra_args`` appended) and the line it prints once it
    follows the stream."""
    stack = Stack(SIM, endpoint=endpoint)
    if kind in ("observer", "frame-key"):
        extra = ["--frame-key"] if kind == "frame-key" else []
        return stack.client_command("bench.observer_proc", *extra_args, "--out", str(out),
                                    *extra), "ready"
    if kind == "evaluator":
        return stack.client_command(EVALUATOR, *extra_args, "--out", str(out),
                                    "--idle-timeout", "600"), READY_LINES[EVALUATOR]
    if kind == "viz":
        return stack.client_command(VISUALISER, *extra_args, "--out", str(out), "--nice",
                                    "0"), "acs-viz: following"
    return stack.client_command(TRAINER, *extra_args, "--out", str(out), "--progress-every",
                                "1", *TRAINER_SETS), "trainer"


def outcome(kind: str, observer: Child, out: Path, published: int) -> dict[str, Any]:
    """What the observer says it got and lost, after it stopped (``published``: frames the
    server published in all; ``exact``: what it got plus what it reported lost is all)."""
    if kind in ("observer", "frame-key"):
        seen = json.loads(out.read_text())
        got = sum(b - a + 1 for a, b in seen["seen"])
        lost = seen["lost_frames"]
        return {"frames": got, "lost_frames": lost, "exact": got + lost == published,
                "missing": published - got}
    if kind == "evaluator":
        report = json.loads(out.read_text()) if out.exists() else {}
        return {"episodes": report.get("episodes"), "lost_frames": report.get("lost_frames")}
    lines = observer.seen
    if kind == "viz":
        summary = next((x for x in lines if "acs-viz: logged" in x), "")
        return {"summary": summary.strip()}
    return {"lost_frames": next((json.loads(x).get("lost_frames") for x in reversed(lines)
                                 if x.startswith("{")), None)}


def run_kind(kind: str, warm_s: float, stop_s: float, folder: Path,
             server_args: tuple[str, ...] = (),
             observer_args: tuple[str, ...] = ()) -> dict[str, Any]:
    """One stall measurement with one observer kind (``server_args``, ``observer_args``: more
    flags for the server and the observer)."""
    stack = Stack(SIM)
    endpoint = stack.endpoint
    out = folder / {"viz": f"{kind}.rrd", "trainer": kind}.get(kind, f"{kind}.json")
    server = Child(stack.server_command(ServerSpec(agents=3, command_timeout_s=HOLD_S,
                                                   extra=tuple(server_args))))
    argv, ready = observer_command(kind, endpoint, out, observer_args)
    observer = Child(argv, stream="stdout" if kind in ("trainer", "evaluator") else "stderr")
    agent = None
    try:
        observer.wait_line(ready, timeout_s=60)
        agent = Child(stack.client_command(AGENT, "--log-level", "WARNING"))
        with open_client(endpoint) as session:
            wait_flying(session)
            running = rate(session, warm_s)
            os.kill(observer.popen.pid, signal.SIGSTOP)
            stopped, slowest = rates(session, stop_s)
            os.kill(observer.popen.pid, signal.SIGCONT)
            agent.stop()
            last = latest_seq(session)
        caught_up_s = wait_idle(observer.popen.pid)
        observer.stop(timeout_s=30)
        while observer.line(0.5) is not None:      # the lines it printed on the way out
            pass
        published = 0 if last is None else last + 1
        return {"kind": kind, "rate_running": round(running, 1),
                "rate_stopped": round(stopped, 1),
                "ratio": round(stopped / running, 3) if running else None,
                "slowest_second": round(slowest, 1), "published": published,
                "catch_up_s": round(caught_up_s, 1),
                **outcome(kind, observer, out, published)}
    finally:
        for proc in (agent, observer, server):
            if proc is not None:
                proc.kill()


def line(result: dict[str, Any], stop_s: float) -> str:
    """One printed line: both rates side by side, the verdict, and what was recovered."""
    verdict = "PASS" if (result["ratio"] or 0) >= GOAL else "MISS"
    rest = {k: v for k, v in result.items()
            if k not in ("kind", "rate_running", "rate_stopped", "ratio")}
    return (f"{result['kind']:10s} running {result['rate_running']:8.1f} frames/s   stopped "
            f"{stop_s:g}s {result['rate_stopped']:8.1f} frames/s   ratio {result['ratio']}  "
            f"{verdict}   {json.dumps(rest)}")


def main(argv: list[str] | None = None) -> int:
    """Run the stall measurements; print a line per observer kind."""
    p = command_parser("python -m bench.stall_bench", __doc__)
    p.add_argument("--stop", type=float, default=20.0, help="seconds the observer is stopped")
    p.add_argument("--warm", type=float, default=5.0, help="seconds measured before")
    p.add_argument("--kinds", default=",".join(KINDS), help=f"some of {','.join(KINDS)}")
    p.add_argument("--history-frames", type=int, default=None,
                   help="the server's --history-frames (default: the server's default)")
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    kinds = [k.strip() for k in args.kinds.split(",") if k.strip()]
    unknown = set(kinds) - set(KINDS)
    if unknown:
        p.error(f"unknown kinds {sorted(unknown)}")
    results = []
    with tempfile.TemporaryDirectory(prefix="stall-") as folder:
        for kind in kinds:
            extra = (() if args.history_frames is None
                     else ("--history-frames", str(args.history_frames)))
            result = run_kind(kind, args.warm, args.stop, Path(folder), extra)
            results.append(result)
            print(line(result, args.stop), flush=True)
    if args.out is not None:
        write_json_atomic(args.out, {"stop_s": args.stop, "warm_s": args.warm,
                                      "results": results})
    return 0


if __name__ == "__main__":
    sys.exit(main())
