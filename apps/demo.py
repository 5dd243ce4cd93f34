"""``acs-demo``: the main job on one machine: server, agent, evaluator and recorder.

    acs-demo --episodes 5 --scenario wargame --agents 3

Starts each as its own process talking over Zenoh on loopback: the ACS-like server, the
evaluator (``acs-evaluator``), the Rerun recorder (``acs-viz --save``) and the agent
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
import subprocess
import sys
from pathlib import Path

from acs_bridge.session import free_loopback_endpoint
from acs_bridge.zenoh_config import add_zenoh_arguments, zenoh_options
from agents.pilots.shipped import shipped_policy
from apps.evaluator import READY_LINE
from apps.viz import READY_LINE as VIZ_READY_LINE
from launch.output import say
from launch.procs import module, start, stop_all, wait_for_line
from launch.watch import SERVER_IDLE_EXIT_S, failed_exits, wait_for

SIM = "demo"
INTERRUPTED = "interrupted"
"""The failure of a demo stopped by Ctrl-C (exit status 130)."""


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface of ``acs-demo``."""
    p = argparse.ArgumentParser(prog="acs-demo", description=__doc__.splitlines()[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--scenario", default="wargame")
    p.add_argument("--agents", type=int, default=3)
    p.add_argument("--episodes", type=int, default=5)
    p.add_argument("--worlds", type=int, default=1, help="K batched worlds of the server")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=Path("runs"))
    p.add_argument("--no-record", action="store_true", help="do not write a Rerun recording")
    p.add_argument("--policy", default=None,
                   help="checkpoint (or exported actor, .ts) to fly, or a scripted policy: "
                   "'greedy' or 'planner' (default: the shipped policy of the scenario and "
                   "agent count)")
    add_zenoh_arguments(p)   # given to every child process
    return p


SCRIPTED = ("greedy", "planner")
"""``--policy`` values that name a scripted policy of ``acs-agent`` rather than a checkpoint."""


def agent_arguments(policy: str | None, scenario: str, agents: int) -> list[str]:
    """``acs-agent``'s arguments: a checkpoint, or the scripted policy to fly."""
    if policy in SCRIPTED:
        return ["--policy", policy]
    if policy is not None:
        return [policy]
    shipped = shipped_policy(scenario, agents)
    if shipped is not None:
        return [str(shipped)]
    print(f"acs-demo: no trained policy shipped for {scenario} with {agents} UAVs "
          "(policies/best.json); flying the greedy scripted policy", file=sys.stderr)
    return []


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``acs-demo``."""
    args = build_parser().parse_args(argv)
    if args.episodes < 1 or args.agents < 1 or args.worlds < 1:
        print("acs-demo: error: --episodes, --agents and --worlds must be at least 1",
              file=sys.stderr)
        return 2
    if args.policy not in (None, *SCRIPTED) and not Path(args.policy).exists():
        print(f"acs-demo: error: no checkpoint {args.policy}", file=sys.stderr)
        return 2
    policy = agent_arguments(args.policy, args.scenario, args.agents)
    endpoint = free_loopback_endpoint()
    zenoh_args = zenoh_options(args).argv()
    common = ["--sim", SIM, "--connect", endpoint, *zenoh_args]
    args.out.mkdir(parents=True, exist_ok=True)
    report, recording = args.out / "demo-eval.json", args.out / "demo.rrd"
    procs: dict[str, subprocess.Popen] = {}
    failure = None
    try:
        procs["server"] = start(module(
            "apps.server", "--listen", endpoint, "--sim", SIM, "--scenario", args.scenario,
            "--agents", str(args.agents), "--worlds", str(args.worlds), "--seed", str(args.seed),
            "--idle-exit", str(SERVER_IDLE_EXIT_S), "--log-level", "WARNING", *zenoh_args))
        evaluator = procs["evaluator"] = start(module(
            "apps.evaluator", *common, "--episodes", str(args.episodes), "--json",
            str(report), "--log-level", "INFO"), stdout=subprocess.PIPE, text=True)
        wait_for_line(evaluator, READY_LINE, timeout_s=60)
        if not args.no_record:
            viz = procs["visualiser"] = start(
                module("apps.viz", *common, "--save", str(recording)),
                stdout=subprocess.PIPE, text=True)
            wait_for_line(viz, VIZ_READY_LINE, timeout_s=60)
        procs["agent"] = start(module("apps.agent", *policy, *common,
                                      "--log-level", "WARNING"))
        wait_for(procs, "evaluator")
        say(evaluator.stdout.read().rstrip("\n"))
    except KeyboardInterrupt:
        failure = INTERRUPTED
    except (RuntimeError, TimeoutError) as exc:
        failure = str(exc)
    finally:
        stop_all(list(procs.values()))
    return conclude(failure, procs, report, None if args.no_record else recording)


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


if __name__ == "__main__":
    sys.exit(main())
