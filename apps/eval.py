"""``acs-eval``: evaluate a checkpoint over the gateway and report the paper's metrics.

    acs-eval runs/train/policy.pt --episodes 1000 --out runs/train/eval.json
    acs-eval runs/train/policy.pt --flight actor      # the actor alone, no shield or homing
    acs-eval greedy --episodes 100                    # a scripted policy: greedy or planner

Starts the server (engine, scenario and agent count from the checkpoint's meta unless given:
``--engine jsbsim`` evaluates a policy trained on the built-in engine on JSBSim), the
evaluator (``acs-evaluator``) and the agent (``acs-agent CHECKPOINT``, deterministic, with the
flight flags given here) as separate processes on a free loopback endpoint, waits for
``--episodes`` episodes (saying how many are done every ``--progress-every`` seconds), prints the
Markdown table and writes the JSON report to ``--out`` (default ``runs/eval-NAME.json``, NAME
the checkpoint's folder or the scripted policy: ``episodes``, ``steps_per_episode``,
``arrivals_per_episode``, ``detections_per_episode``, ``success_rate``, ``complete``, ...)
with a ``policy`` entry saying what flew: the checkpoint and its SHA-256, the learner, and the
``flight`` options in force (``shield``, ``homing_m``, ``rules``, ...), or ``scripted`` and
its name. A scripted policy flies ``--scenario`` (default wargame) with ``--agents`` (3).

The checkpoint is loaded and verified (its SHA-256 against the sidecar) before any process
starts; then all three children are watched: if the agent or the server exits before the
evaluator is done, everything is stopped at once. Exit status 0 only with a complete report;
otherwise 1 (2 for an unusable checkpoint or bad flags), the failing child named with how it
ended, and no report left behind (on Ctrl-C the evaluator's partial report stays,
``complete: false``).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path
from typing import Any, NamedTuple

from acs_bridge.zenoh_config import add_zenoh_arguments, zenoh_options
from agents.learn.checkpoint import Checkpoint, CheckpointError, load_checkpoint
from apps.agent import POLICIES
from apps.flight_flags import (
    DEFAULT_FLIGHT,
    add_flight_arguments,
    flight_argv,
    flight_report,
    resolve_flight,
)
from launch.atomic import write_json_atomic
from launch.cli import (
    add_out,
    add_progress_every,
    command_parser,
    non_negative_int,
    positive_int,
)
from launch.output import say
from launch.output_claim import run_claiming
from launch.stack import AGENT, EVALUATOR, ServerSpec, Stack
from launch.watch import ChildFailedError

SIM = "eval"
EVAL_SEED = 12345
"""Default ``--seed``: the layout seed of the project's evaluations."""
SCRIPTED = tuple(sorted(POLICIES))
"""The scripted policies ``acs-eval`` flies by name (``acs-agent --policy``)."""
REPORTS = Path("runs")
"""Where a report goes without ``--out`` (``eval-NAME.json``)."""


class Plan(NamedTuple):
    """What one evaluation flies: the server, the agent's flags, the report's ``policy``."""

    spec: ServerSpec
    agent: list[str]
    policy: dict[str, Any]
    name: str
    """The checkpoint's folder or the scripted policy (the label, the report's name)."""


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface of ``acs-eval``."""
    p = command_parser("acs-eval", __doc__)
    p.add_argument("checkpoint", type=Path, metavar="POLICY",
                   help="the checkpoint (policy.pt) to evaluate, or a scripted policy: "
                   + ", ".join(SCRIPTED))
    p.add_argument("--episodes", type=positive_int, default=1000,
                   help="finished episodes to evaluate")
    add_out(p, "the JSON report (default: runs/eval-NAME.json, NAME the checkpoint's folder "
            "or the scripted policy)")
    p.add_argument("--worlds", type=positive_int, default=8, help="K batched worlds")
    p.add_argument("--engine", default=None,
                   help="acs-server --engine (acs-like, mpe, jsbsim, bluesky); default: the "
                   "checkpoint's")
    p.add_argument("--scenario", default=None, help="default: the checkpoint's")
    p.add_argument("--agents", type=positive_int, default=None,
                   help="default: the checkpoint's")
    p.add_argument("--seed", type=non_negative_int, default=EVAL_SEED,
                   help="seed of the server's layouts")
    p.add_argument("--label", default=None, help="row label of the table (default: NAME)")
    add_progress_every(p, 10.0, "episodes done")
    p.add_argument("--clamp-speed", action="store_true",
                   help="accept an engine with another speed range (acs-agent --clamp-speed)")
    add_flight_arguments(p)
    add_zenoh_arguments(p)   # given to every child process
    return p


def policy_entry(ckpt: Checkpoint, args: argparse.Namespace) -> dict[str, Any]:
    """The report's ``policy``: which checkpoint flew, its learner and the flight in force
    (resolved from the flags as ``acs-agent`` resolves them)."""
    return {"checkpoint": str(ckpt.path),
            "sha256": hashlib.sha256(ckpt.path.read_bytes()).hexdigest(),
            "learner": ckpt.hparams.algo,
            "flight": flight_report(resolve_flight(args, ckpt.flight))}


def checkpoint_plan(args: argparse.Namespace) -> Plan:
    """The plan of a checkpoint: loaded and verified here, before any process starts
    (``CheckpointError``, ``ValueError``); engine, scenario and agents from its meta."""
    ckpt = load_checkpoint(args.checkpoint)
    meta = ckpt.meta
    spec = ServerSpec(scenario=args.scenario or meta.get("scenario_source") or meta["scenario"],
                      agents=args.agents or len(meta["agents"]), worlds=args.worlds,
                      seed=args.seed, engine=args.engine or meta.get("engine", "acs-like"),
                      command_timeout_s=60)
    agent = [str(args.checkpoint), *flight_argv(args),
             *(["--clamp-speed"] if args.clamp_speed else [])]
    return Plan(spec, agent, policy_entry(ckpt, args),
                args.checkpoint.parent.name or args.checkpoint.name)


def scripted_plan(args: argparse.Namespace) -> Plan:
    """The plan of a scripted policy (``ValueError`` for flags that are for checkpoints)."""
    name = str(args.checkpoint)
    if flight_argv(args) not in ([], ["--flight", DEFAULT_FLIGHT]) or args.clamp_speed:
        raise ValueError(f"the flight flags and --clamp-speed are for checkpoints, not for "
                         f"the scripted {name} policy")
    spec = ServerSpec(scenario=args.scenario or "wargame", agents=args.agents or 3,
                      worlds=args.worlds, seed=args.seed, engine=args.engine,
                      command_timeout_s=60)
    return Plan(spec, ["--policy", name], {"scripted": name}, name)


def is_scripted(policy: Path) -> bool:
    """Whether ``POLICY`` names a scripted policy (a file of that name is a checkpoint)."""
    return str(policy) in SCRIPTED and not policy.exists()


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``acs-eval``."""
    args = build_parser().parse_args(argv)
    try:
        plan = scripted_plan(args) if is_scripted(args.checkpoint) else checkpoint_plan(args)
    except (CheckpointError, ValueError) as exc:
        print(f"acs-eval: error: {exc}", file=sys.stderr)
        return 2
    label = args.label or plan.name
    report = args.out or REPORTS / f"eval-{plan.name}.json"
    return run_claiming("acs-eval", [report],
                        lambda: evaluate(args, plan, label, report))


def evaluate(args: argparse.Namespace, plan: Plan, label: str, report: Path) -> int:
    """Fly ``plan`` under the evaluator and add the policy to its report; the exit status."""
    report.parent.mkdir(parents=True, exist_ok=True)
    report.unlink(missing_ok=True)   # a stale report must not pass for this one
    stack = Stack(SIM, zenoh_options(args).argv(), zenoh_options=zenoh_options(args))
    evaluator = ["--episodes", str(args.episodes), "--out", str(report), "--label", label,
                 "--log-level", "WARNING", "--progress-every", f"{args.progress_every:g}"]
    status = run(stack, plan.spec, evaluator, [*plan.agent, "--log-level", "WARNING"], report)
    if status == 0:
        write_json_atomic(report, {**json.loads(report.read_text()), "policy": plan.policy})
    return status


def run(stack: Stack, spec: ServerSpec, evaluator_args: list[str], agent_args: list[str],
        report: Path) -> int:
    """Start the server and wait until it answers, then the evaluator and the agent; watch
    all three until the evaluator is done or another one dies; the exit status. The report
    is kept only on success (and on Ctrl-C, where the evaluator's report says whether it is
    ``complete``)."""
    failed, interrupted = True, False
    with stack:
        try:
            stack.start_server(spec)   # BlueSky takes 6-25 s to start
            evaluator = stack.start_client("evaluator", EVALUATOR, *evaluator_args, ready=True)
            stack.start_client("agent", AGENT, *agent_args)
            ended = stack.wait("evaluator")
            say(evaluator.stdout.read().rstrip("\n"))
            if not ended.ok:
                raise ChildFailedError(str(ended))
            failed = False
        except KeyboardInterrupt:
            interrupted = True
            print("acs-eval: interrupted; stopping", file=sys.stderr)
        except (RuntimeError, TimeoutError) as exc:
            print(f"acs-eval: error: {exc}; stopping everything", file=sys.stderr)
    if failed and not interrupted:
        report.unlink(missing_ok=True)   # whatever the evaluator saw is not this evaluation
    if not report.exists():
        print("acs-eval: no report written", file=sys.stderr)
        return 1
    say(f"evaluation report: {report}")
    return 130 if interrupted else 0


EXIT_CODES = {0: "a complete report was written",
              1: "a child failed or the evaluation was incomplete; no report left",
              2: "bad flags, an unusable checkpoint, or the report is written by another live "
                 "run",
              130: "interrupted (Ctrl-C); the evaluator's partial report stays"}
"""What each exit status of ``acs-eval`` means."""


if __name__ == "__main__":
    sys.exit(main())
