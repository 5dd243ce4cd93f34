"""``acs-bench``: the gateway's throughput and latency, side by side with its baselines.

    acs-bench --out bench.json            # full run: 3 s per measurement, K = 1024
    acs-bench --quick --out /tmp/q.json   # tiny sizes and durations (the test suite's run)
    acs-bench --scaling --out bench.json  # also bench.scaling_bench's K x N grid (minutes)
    acs-bench --cpus same --out b.json    # both ends of each Zenoh run on one CPU

Measured in one run: a bare Zenoh ping-pong of a frame-sized payload between two processes,
lockstep over Zenoh with one world, K batched worlds over Zenoh, the same K in process (with and
without frame building), per-phase microseconds, mpe2 ``simple_spread_v4`` in process, the
trainer's throughput (MADDPG and fast-MARDPG updates per second, share of its time in updates)
and VMAS ``simple_spread``. Prints a table with the ratios and PASS/MISS for each target of
the project's speed goals, and writes everything as JSON, with every package version and
the machine.

Exit status (:mod:`bench.verdict`): 0 when every figure was measured, whatever the targets
say; 1 when a measurement of the gateway itself failed; 2 for a bad command line; 3 when an
anchor (the bare ping-pong, mpe2, VMAS) could not run, unless ``--allow-missing`` is given,
which prints it as MISSING with its reason and exits 0.
"""

from __future__ import annotations

import argparse
import datetime
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from acs_bridge.zenoh_config import add_zenoh_arguments, zenoh_options
from bench import environment, measure, scaling_bench, scaling_report, trainer_bench, verdict
from bench.phases import tick_phases
from bench.placement import PLACEMENTS
from bench.timing import Timed
from launch.atomic import write_json_atomic
from launch.cli import add_out, command_parser, int_within, positive_float

FULL = {"seconds": 3.0, "worlds": 1024}
"""Defaults of a full run."""
QUICK = {"seconds": 0.3, "worlds": 8}
"""Defaults of ``--quick``."""
METRICS = ("raw_zenoh_roundtrips_per_s", "lockstep_steps_per_s", "batched_agent_steps_per_s",
           "inprocess_agent_steps_per_s", "inprocess_engine_agent_steps_per_s",
           "mpe2_env_steps_per_s", "vmas_agent_steps_per_s",
           *(f"{algo}_updates_per_s" for algo in trainer_bench.ALGOS))
"""Every headline figure, in table order; a figure not measured is null and in ``missing``."""
FORMAT = 2
"""Version of the JSON document (2: ``missing`` replaces ``unavailable``, trainer figures,
``packages``, the machine's CPU model)."""


WORLD_COUNT = int_within(1, 65536)
"""argparse type of ``--worlds``: a world count within [1, 65536]."""


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface of ``acs-bench``."""
    p = command_parser("acs-bench", __doc__)
    p.add_argument("--quick", action="store_true",
                   help=f"tiny run: {QUICK['worlds']} worlds, {QUICK['seconds']} s per "
                   "measurement (the trainer's warm-up still fills 2048 transitions)")
    p.add_argument("--seconds", type=positive_float, default=None,
                   help=f"timed seconds per measurement (default {FULL['seconds']}, "
                   f"--quick {QUICK['seconds']})")
    p.add_argument("--worlds", type=WORLD_COUNT, default=None,
                   help=f"K for the batched, in-process and VMAS runs (default "
                   f"{FULL['worlds']}, --quick {QUICK['worlds']})")
    add_out(p, "the figures as JSON (atomically)")
    p.add_argument("--allow-missing", action="store_true",
                   help="an anchor that cannot run (bare ping-pong, mpe2, VMAS) is reported as "
                   "MISSING with its reason instead of failing the run (exit 3)")
    p.add_argument("--scaling", action="store_true",
                   help="also run bench.scaling_bench's K x N grid in process, --seconds per "
                   "case (takes minutes), stored under 'scaling'")
    p.add_argument("--scaling-plot", type=Path, default=None, metavar="PATH",
                   help="write the scaling grid's plot to PATH as PNG (implies --scaling)")
    p.add_argument("--cpus", choices=PLACEMENTS, default="any",
                   help="where the two processes of the ping-pong, lockstep and batched runs "
                   "go: any (the scheduler decides, default), same (one CPU) or split (one "
                   "each); see bench/placement.py")
    add_zenoh_arguments(p)   # for the Zenoh runs: the server, the pong side and the client
    return p


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """Parse and complete the arguments; exits with a clear message on bad ones."""
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    defaults = QUICK if args.quick else FULL
    args.seconds = args.seconds or defaults["seconds"]
    args.worlds = args.worlds or defaults["worlds"]
    args.scaling = args.scaling or args.scaling_plot is not None
    scaling_bench.check_output(parser, "--scaling-plot", args.scaling_plot)
    if args.out is not None:
        parent = args.out.parent if str(args.out.parent) else Path(".")
        if args.out.is_dir():
            parser.error(f"--out {args.out} is a directory, not a file path")
        if not parent.is_dir():
            parser.error(f"--out {args.out}: folder {parent} does not exist")
    return args


class Run:
    """Collects figures, details and the reason of every measurement that could not run."""

    def __init__(self) -> None:
        self.figures: dict[str, float | None] = dict.fromkeys(METRICS)
        self.details: dict[str, Any] = {}
        self.missing: dict[str, str] = {}
        self.scaling: dict[str, Any] | None = None

    def attempt(self, what: str, body: Callable[[], None], also: tuple[str, ...] = ()) -> None:
        """Run one measurement; a failure is recorded as the reason of ``what`` and of the
        figures in ``also`` it left unmeasured, not raised."""
        print(f"acs-bench: measuring {what} ...", file=sys.stderr, flush=True)
        try:
            body()
        except Exception as exc:  # a benchmark reports what failed and goes on
            reason = f"failed: {type(exc).__name__}: {exc}"
            self.missing[what] = reason
            for key in also:
                if self.figures[key] is None:
                    self.missing.setdefault(key, reason)

    def timed(self, key: str, result: Timed | str, scale: float = 1.0) -> Timed | None:
        """Record ``result`` (a timing, or the reason there is none) under ``key``."""
        if isinstance(result, str):
            self.missing[key] = result
            return None
        self.figures[key] = result.rate * scale
        return result

    def account(self) -> None:
        """Give every figure still null a reason (a measurement that forgot to say why)."""
        for key, value in self.figures.items():
            if value is None and key not in self.missing:
                self.missing[key] = "no figure and no reason recorded"


def measure_all(args: argparse.Namespace) -> Run:
    """Every measurement, in an order that keeps the Zenoh ones apart from torch's threads."""
    run, k, secs, n = Run(), args.worlds, args.seconds, measure.AGENTS
    options = zenoh_options(args)
    link = measure.Link(server=options, client=options)
    size = measure.frame_size()
    where = args.cpus
    run.details.update(frame_bytes=size, worlds=k, agents=n, seconds=secs,
                       scenario=measure.SCENARIO, cpus=where)

    def raw() -> None:
        fifo = run.timed("raw_zenoh_roundtrips_per_s",
                         measure.raw_pingpong(size, secs, "fifo", link, where))
        queued = measure.raw_pingpong(size, secs, "queue", link, where)
        run.details.update(raw_zenoh_p50_us=fifo.p50_us,
                           raw_zenoh_queue_roundtrips_per_s=queued.rate,
                           raw_zenoh_queue_p50_us=queued.p50_us)

    def lockstep() -> None:
        t = run.timed("lockstep_steps_per_s", measure.served(1, secs, link, placement=where))
        run.details["lockstep_p50_us"] = t.p50_us

    def batched() -> None:
        t = run.timed("batched_agent_steps_per_s", measure.served(k, secs, link, placement=where),
                      scale=k * n)
        run.details.update(batched_ticks_per_s=t.rate, batched_p50_us=t.p50_us)

    def inprocess() -> None:
        frames, alone = measure.inprocess(k, secs)
        run.timed("inprocess_agent_steps_per_s", frames, scale=k * n)
        run.timed("inprocess_engine_agent_steps_per_s", alone, scale=k * n)

    def phases() -> None:
        budget = min(secs, 1.0)
        run.details["phases_us"] = {str(w): tick_phases(w, budget) for w in sorted({1, k})}

    for what, body in (("raw_zenoh_roundtrips_per_s", raw), ("lockstep_steps_per_s", lockstep),
                       ("batched_agent_steps_per_s", batched)):
        run.attempt(what, body)
    run.attempt("inprocess_agent_steps_per_s", inprocess,
                also=("inprocess_engine_agent_steps_per_s",))
    run.attempt("phases_us", phases)
    run.attempt("mpe2_env_steps_per_s",
                lambda: run.timed("mpe2_env_steps_per_s", measure.mpe2_spread(secs)))
    run.details["trainer"] = {"setup": trainer_bench.setup()}
    for algo in trainer_bench.ALGOS:
        run.attempt(f"{algo}_updates_per_s", lambda algo=algo: _trainer(run, algo, secs))
    run.attempt("vmas_agent_steps_per_s", lambda: _vmas(run, k, secs))
    if args.scaling:  # last: its allocator setting and big batches touch nothing else
        run.attempt("scaling", lambda: _scaling(run, args))
    run.account()
    return run


def _scaling(run: Run, args: argparse.Namespace) -> None:
    """The scaling grid of :mod:`bench.scaling_bench`, ``--seconds`` per case; its plot."""
    run.scaling = scaling_bench.run_grid(scaling_bench.Grid(budget_s=args.seconds),
                                         ["acs-bench", *args.argv])
    if args.scaling_plot is not None:
        scaling_report.write_plot(run.scaling, args.scaling_plot)


def _trainer(run: Run, algo: str, secs: float) -> None:
    """One learner's online training throughput; the share of time in updates in details."""
    result = trainer_bench.trainer_throughput(algo, secs)
    run.figures[f"{algo}_updates_per_s"] = result["updates_per_s"]
    run.details["trainer"][algo] = result


def _vmas(run: Run, k: int, secs: float) -> None:
    """VMAS simple_spread with its default 3 agents: agent-steps = K x 3 per step."""
    agents = 3
    result = measure.vmas_spread(k, secs, agents)
    if isinstance(result, str):
        run.timed("vmas_agent_steps_per_s", result)
        return
    timed, threads = result
    run.details.update(vmas_agents=agents, vmas_envs=k, vmas_torch_threads=threads)
    run.timed("vmas_agent_steps_per_s", timed, scale=k * agents)


def report(args: argparse.Namespace, run: Run) -> dict[str, Any]:
    """The JSON document of one run, with its exit status."""
    return {
        "tool": "acs-bench", "format": FORMAT,
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "command": ["acs-bench", *args.argv],
        "machine": environment.machine(), "versions": environment.versions(),
        "packages": environment.packages(), "quick": args.quick,
        "allow_missing": args.allow_missing,
        "exit_status": verdict.exit_status(run.missing, args.allow_missing),
        **run.figures, "missing": run.missing, "anchors": list(verdict.ANCHORS),
        "ratios": verdict.ratios(run.figures), "targets": verdict.targets(run.figures),
        "details": run.details,
        **({} if run.scaling is None else {"scaling": run.scaling}),
    }


def _fmt(value: float | None) -> str:
    if value is None:
        return "null"
    return f"{value:,.0f}" if abs(value) >= 100 else f"{value:.3g}"


def _trainer_lines(details: dict[str, Any]) -> list[str]:
    """The trainer's share of time in updates and its update time, per learner."""
    lines = []
    for algo in trainer_bench.ALGOS:
        result = details.get("trainer", {}).get(algo)
        if result is not None:
            lines.append(f"  {algo + '_update_share':40s} {result['update_share']:>16.1%}")
            lines.append(f"  {algo + '_update_ms':40s} {_fmt(result['update_ms']):>16s}")
    return lines


def print_table(doc: dict[str, Any]) -> None:
    """Print the figures, ratios and targets as an aligned table; MISSING says why."""
    missing = doc["missing"]
    lines = [f"{'figure':42s} {'value':>16s}"]
    for key in METRICS:
        value = "MISSING" if doc[key] is None else _fmt(doc[key])
        lines.append(f"{key:42s} {value:>16s}  {missing.get(key, '')}".rstrip())
    d = doc["details"]
    for key in ("raw_zenoh_queue_roundtrips_per_s", "batched_ticks_per_s", "lockstep_p50_us",
                "raw_zenoh_p50_us", "batched_p50_us", "frame_bytes"):
        if key in d:
            lines.append(f"  {key:40s} {_fmt(d[key]):>16s}")
    lines.extend(_trainer_lines(d))
    lines.append("")
    for key, value in doc["ratios"].items():
        lines.append(f"{key:42s} {'MISSING' if value is None else _fmt(value):>16s}")
    lines.append("")
    for name, t in doc["targets"].items():
        value = "" if t["value"] is None else _fmt(t["value"])   # the result says MISSING
        needs = f" (no {', '.join(t['missing'])})" if t.get("missing") else ""
        lines.append(f"{name:42s} {value:>16s}  {t['result']}{needs}")
    for what, reason in missing.items():
        if what not in METRICS:
            lines.append(f"{what}: MISSING: {reason}")
    print("\n".join(lines))


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``acs-bench``; the exit status of :mod:`bench.verdict`."""
    args = parse_args(argv)
    run = measure_all(args)
    doc = report(args, run)
    if args.out is not None:
        write_json_atomic(args.out, doc)  # first, so that a closed stdout cannot lose the figures
    print_table(doc)
    if "scaling" in doc:
        print("\n" + scaling_report.format_report(doc["scaling"], scaling_bench.PHASES))
    for line in verdict.complaints(run.missing, args.allow_missing):
        print(line, file=sys.stderr)
    return doc["exit_status"]


EXIT_CODES = {0: "every figure measured (PASS or MISS against its target)",
              2: "bad flags",
              3: "an anchor could not run (without --allow-missing)"}
"""What each exit status of ``acs-bench`` means."""


if __name__ == "__main__":
    sys.exit(main())
