"""``acs-eval``: evaluate a checkpoint over the gateway and report the paper's metrics.

    acs-eval runs/wargame/policy.pt --episodes 1000 --json runs/wargame/eval.json

Starts the server (engine, scenario and agent count from the checkpoint's meta unless given:
``--engine jsbsim`` evaluates a policy trained on the built-in engine on JSBSim), the
evaluator (``acs-evaluator``) and the agent (``acs-agent CHECKPOINT``, deterministic) as
separate processes on a free loopback endpoint, waits for ``--episodes`` episodes, prints the
Markdown table and writes the JSON report (``episodes``, ``steps_per_episode``,
``arrivals_per_episode``, ``detections_per_episode``, ``success_rate``, ``complete``, ...).

The checkpoint is loaded and verified (its SHA-256 against the sidecar) before any process
starts; then all three children are watched: if the agent or the server exits before the
evaluator is done, everything is stopped at once. Exit status 0 only with a complete report;
otherwise 1 (2 for an unusable checkpoint), the failing child named with how it ended, and no
report left behind (on Ctrl-C the evaluator's partial report stays, ``complete: false``).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

from acs_bridge.client import Client, GatewayTimeoutError
from acs_bridge.session import RouterUnreachableError, free_loopback_endpoint
from acs_bridge.zenoh_config import ZenohOptions, add_zenoh_arguments, zenoh_options
from agents.learn.checkpoint import CheckpointError, load_checkpoint, sidecar_path
from apps.evaluator import READY_LINE
from launch.output import say
from launch.procs import module, start, stop_all, wait_for_line
from launch.watch import SERVER_IDLE_EXIT_S, ChildFailedError, wait_for, wait_until_serving

SIM = "eval"


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface of ``acs-eval``."""
    p = argparse.ArgumentParser(prog="acs-eval", description=__doc__.splitlines()[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("checkpoint", type=Path)
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--json", type=Path, default=None, help="write the report here")
    p.add_argument("--worlds", type=int, default=8, help="K batched worlds")
    p.add_argument("--engine", default=None,
                   help="acs-server --engine (acs-like, mpe, jsbsim, bluesky); default: the "
                   "checkpoint's")
    p.add_argument("--scenario", default=None, help="default: the checkpoint's")
    p.add_argument("--agents", type=int, default=None, help="default: the checkpoint's")
    p.add_argument("--seed", type=int, default=12345, help="seed of the server's layouts")
    p.add_argument("--label", default=None, help="row label of the table")
    p.add_argument("--clamp-speed", action="store_true",
                   help="accept an engine with another speed range (acs-agent --clamp-speed)")
    add_zenoh_arguments(p)   # given to every child process
    return p


def _meta(checkpoint: Path) -> dict:
    """The checkpoint's meta, read from its JSON sidecar (no torch needed)."""
    try:
        return json.loads(sidecar_path(checkpoint).read_text())["meta"]
    except (OSError, ValueError, KeyError) as exc:
        raise ValueError(f"cannot read the meta of {checkpoint}: {exc}") from exc


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``acs-eval``."""
    args = build_parser().parse_args(argv)
    if args.episodes < 1 or args.worlds < 1:
        print("acs-eval: error: --episodes and --worlds must be at least 1", file=sys.stderr)
        return 2
    try:
        meta = _meta(args.checkpoint)
    except ValueError as exc:
        print(f"acs-eval: error: {exc}", file=sys.stderr)
        return 2
    scenario = args.scenario or meta.get("scenario_source") or meta["scenario"]
    engine = args.engine or meta.get("engine", "acs-like")  # info.engine is the --engine name
    agents = args.agents or len(meta["agents"])
    label = args.label or f"{args.checkpoint.parent.name or args.checkpoint.name}"
    report = args.json or args.checkpoint.with_name("eval.json")
    report.unlink(missing_ok=True)   # a stale report must not pass for this one
    endpoint = free_loopback_endpoint()
    zenoh_args = zenoh_options(args).argv()
    common = ["--sim", SIM, "--connect", endpoint, *zenoh_args]
    try:
        load_checkpoint(args.checkpoint)   # a broken file fails here, before any process
    except CheckpointError as exc:
        print(f"acs-eval: error: {exc}", file=sys.stderr)
        return 2
    commands = {
        "server": module("apps.server", "--listen", endpoint, "--sim", SIM, "--engine", engine,
            "--scenario", scenario,
            "--agents", str(agents), "--worlds", str(args.worlds), "--seed", str(args.seed),
            "--command-timeout", "60", "--idle-exit", str(SERVER_IDLE_EXIT_S),
            "--log-level", "WARNING", *zenoh_args),
        "evaluator": module(
            "apps.evaluator", *common, "--episodes", str(args.episodes), "--json",
            str(report), "--label", label, "--log-level", "WARNING"),
        "agent": module(
            "apps.agent", str(args.checkpoint), *common, "--log-level", "WARNING",
            *(["--clamp-speed"] if args.clamp_speed else [])),
    }
    return run(commands, report, server_answers(endpoint, zenoh_options(args)))


def server_answers(endpoint: str, options: ZenohOptions) -> Callable[[], bool]:
    """A check that the evaluation's server answers ``info`` on ``endpoint`` (2 s a try)."""
    def answers() -> bool:
        try:
            with Client(sim=SIM, connect=endpoint, agent="acs-eval", timeout_s=2.0,
                        commands=False, zenoh_options=options) as client:
                return client.info is not None
        except (GatewayTimeoutError, RouterUnreachableError):
            return False
    return answers


def run(commands: dict[str, list[str]], report: Path,
        serving: Callable[[], bool] = lambda: True) -> int:
    """Start the server and wait until ``serving()`` says it answers, then the
    evaluator and the agent; watch all three until the evaluator is done or another one
    dies; the exit status. The report is kept only on success (and on
    Ctrl-C, where the evaluator's report says whether it is ``complete``)."""
    procs: dict[str, subprocess.Popen] = {}
    failed, interrupted = True, False
    try:
        procs["server"] = start(commands["server"])
        wait_until_serving(procs["server"], serving)   # BlueSky takes 6-25 s to start
        evaluator = procs["evaluator"] = start(commands["evaluator"], stdout=subprocess.PIPE,
                                               text=True)
        wait_for_line(evaluator, READY_LINE, timeout_s=60)
        procs["agent"] = start(commands["agent"])
        ended = wait_for(procs, "evaluator")
        say(evaluator.stdout.read().rstrip("\n"))
        if not ended.ok:
            raise ChildFailedError(str(ended))
        failed = False
    except KeyboardInterrupt:
        interrupted = True
        print("acs-eval: interrupted; stopping", file=sys.stderr)
    except (RuntimeError, TimeoutError) as exc:
        print(f"acs-eval: error: {exc}; stopping everything", file=sys.stderr)
    finally:
        stop_all(list(procs.values()))
    if failed and not interrupted:
        report.unlink(missing_ok=True)   # whatever the evaluator saw is not this evaluation
    if not report.exists():
        print("acs-eval: no report written", file=sys.stderr)
        return 1
    say(f"evaluation report: {report}")
    return 130 if interrupted else 0


if __name__ == "__main__":
    sys.exit(main())
