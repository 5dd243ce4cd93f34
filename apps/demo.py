"""``acs-demo``: the main job on one machine: server, agent, evaluator and recorder.

    acs-demo --episodes 5 --scenario wargame --agents 3

Starts each as its own process talking over Zenoh on loopback: the ACS-like server, the
evaluator (``acs-evaluator``), the Rerun recorder (``acs-viz --out``) and the agent
(``acs-agent`` flying the trained policy shipped for the scenario and agent count, the one
``policies/best.json`` names; ``--policy greedy`` flies the scripted baseline and
``--policy planner`` the radar-aware planner, and a scenario with no shipped policy falls
back to the greedy one, saying so). It waits for
the evaluator to report ``--episodes`` episodes, prints its table, and stops everything
(also on Ctrl-C). Outputs go to ``--out`` (default ``runs/``).

Every child is watched: if one exits before the evaluator is done (or ends badly when
stopped), everything is stopped and ``acs-demo`` exits 1 naming it ("the agent exited with
status 2"); 130 after Ctrl-C; 0 when every child ended well and the report is written.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path
from typing import Any, NamedTuple

from acs_bridge.zenoh_config import add_zenoh_arguments, zenoh_options
from agents.pilots.shipped import shipped_policy
from apps.flight_flags import add_flight_arguments, flight_argv
from launch.atomic import write_json_atomic
from launch.cli import add_out, command_parser, non_negative_int, positive_int
from launch.output import say
from launch.output_claim import run_claiming
from launch.stack import AGENT, EVALUATOR, VISUALISER, ServerSpec, Stack
from launch.watch import failed_exits

SIM = "demo"
INTERRUPTED = "interrupted"
"""The failure of a demo stopped by Ctrl-C (exit status 130)."""


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface of ``acs-demo``."""
    p = command_parser("acs-demo", __doc__)
    p.add_argument("--scenario", default="wargame", help="built-in name or TOML file")
    p.add_argument("--agents", type=positive_int, default=3, help="UAVs per world")
    p.add_argument("--episodes", type=positive_int, default=5, help="episodes to fly")
    p.add_argument("--worlds", type=positive_int, default=1, help="K batched worlds of the server")
    p.add_argument("--seed", type=non_negative_int, default=0, help="seed of the layouts")
    add_out(p, "the report (demo-eval.json) and the recording (demo.rrd): a folder "
            "(default: runs/ for the shipped policy, runs/demo-NAME/ for another)")
    p.add_argument("--record", action=argparse.BooleanOptionalAction, default=True,
                   help="write a Rerun recording")
    p.add_argument("--policy", default=None,
                   help="checkpoint (or exported actor, .ts) to fly, or a scripted policy: "
                   "'greedy' or 'planner' (default: the shipped policy of the scenario and "
                   "agent count)")
    add_flight_arguments(p)
    add_zenoh_arguments(p)   # given to every child process
    return p


SCRIPTED = ("greedy", "planner")
"""``--policy`` values that name a scripted policy of ``acs-agent`` rather than a checkpoint."""


RUNS = Path("runs")
"""Where the outputs go without ``--out`` (the shipped policy's; others in a subfolder)."""


class Choice(NamedTuple):
    """The policy a demo flies."""

    agent: list[str]
    """``acs-agent``'s arguments: a checkpoint, or ``--policy`` and a scripted one."""
    name: str
    """Its name in the table and in the default output folder."""
    shipped: bool
    """Whether it is the policy shipped for the task (the default)."""


def checkpoint_name(path: Path) -> str:
    """A checkpoint's name: its folder for a ``policy.pt``, else the file's stem."""
    return path.parent.name if path.name == "policy.pt" and path.parent.name else path.stem


def choose_policy(policy: str | None, scenario: str, agents: int) -> Choice:
    """The policy ``--policy`` asks for: a scripted one, a checkpoint, or the shipped one
    (the greedy one, said on stderr, where none is shipped for the task)."""
    if policy in SCRIPTED:
        return Choice(["--policy", policy], policy, False)
    if policy is not None:
        return Choice([policy], checkpoint_name(Path(policy)), False)
    shipped = shipped_policy(scenario, agents)
    if shipped is not None:
        return Choice([str(shipped)], checkpoint_name(Path(shipped)), True)
    print(f"acs-demo: no trained policy shipped for {scenario} with {agents} UAVs "
          "(policies/best.json); flying the greedy scripted policy", file=sys.stderr)
    return Choice(["--policy", "greedy"], "greedy", False)


def describe(choice: Choice, task: str) -> str:
    """The line saying what flies."""
    if choice.agent[0] == "--policy":
        return f"acs-demo: flying the scripted {choice.name} policy on {task}"
    kind = "the shipped policy" if choice.shipped else "the policy"
    return f"acs-demo: flying {kind} {choice.agent[0]} on {task}"


def policy_entry(choice: Choice) -> dict[str, Any]:
    """The report's ``policy``: the checkpoint or the scripted policy that flew."""
    if choice.agent[0] == "--policy":
        return {"scripted": choice.name}
    return {"checkpoint": choice.agent[0], "name": choice.name, "shipped": choice.shipped}


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``acs-demo``."""
    args = build_parser().parse_args(argv)
    if args.policy not in (None, *SCRIPTED) and not Path(args.policy).exists():
        print(f"acs-demo: error: no checkpoint {args.policy}", file=sys.stderr)
        return 2
    choice = choose_policy(args.policy, args.scenario, args.agents)
    policy = list(choice.agent)
    if policy[0] != "--policy":
        policy += flight_argv(args)
    out = args.out or (RUNS if choice.shipped else RUNS / f"demo-{choice.name}")
    out.mkdir(parents=True, exist_ok=True)
    report, recording = out / "demo-eval.json", out / "demo.rrd"
    return run_claiming("acs-demo", [report, recording if args.record else None],
                        lambda: fly(args, choice, policy, report, recording))


def fly(args: argparse.Namespace, choice: Choice, policy: list[str], report: Path,
        recording: Path) -> int:
    """Start the stack, fly ``choice`` until the evaluator is done, report; the exit
    status."""
    options = zenoh_options(args)
    task = f"{Path(args.scenario).stem}, {args.agents} agents"
    say(describe(choice, task))
    stack = Stack(SIM, options.argv(), zenoh_options=options)
    failure = None
    with stack:
        try:
            stack.start_server(ServerSpec(args.scenario, args.agents, args.worlds, args.seed))
            evaluator = stack.start_client("evaluator", EVALUATOR, "--episodes",
                                           str(args.episodes), "--out", str(report),
                                           "--label", f"{choice.name} on {task}",
                                           "--log-level", "INFO", ready=True)
            if args.record:
                stack.start_client("visualiser", VISUALISER, "--out", str(recording),
                                   ready=True)
            stack.start_client("agent", AGENT, *policy, "--log-level", "WARNING")
            stack.wait("evaluator")
            say(evaluator.stdout.read().rstrip("\n"))
        except KeyboardInterrupt:
            failure = INTERRUPTED
        except (RuntimeError, TimeoutError) as exc:
            failure = str(exc)
    if failure is None and report.exists():
        write_json_atomic(report, {**json.loads(report.read_text()),
                                   "policy": policy_entry(choice)})
    return conclude(failure, stack.procs, report, recording if args.record else None)


def conclude(failure: str | None, procs: dict[str, subprocess.Popen], report: Path,
             recording: Path | None) -> int:
    """Say what the demo left and return its exit status: 130 after Ctrl-C, 1 if anything
    failed (the first failure, else every child that ended badly, is named), 0 otherwise."""
    if failure is None and (bad := failed_exits(procs)):
        failure = "; ".join(str(e) for e in bad)
    if failure == INTERRUPTED:
        print("acs-demo: interrupted; stopped everything", file=sys.stderr)
    elif failure is not None:
        print(f"acs-demo: error: {failure}; stopped everything", file=sys.stderr)
    if report.exists():
        say(f"evaluation report: {report}")
    if recording is not None and recording.exists():
        say(f"recording: {recording} (open it with: acs-replay {recording})")
    if failure == INTERRUPTED:
        return 130
    return 1 if failure is not None or not report.exists() else 0


EXIT_CODES = {0: "every child ended well and the report is written",
              1: "a child failed; everything was stopped (the child is named)",
              2: "bad flags, no such checkpoint, or an output another live run writes",
              130: "interrupted (Ctrl-C)"}
"""What each exit status of ``acs-demo`` means."""


if __name__ == "__main__":
    sys.exit(main())
