"""Fly a checkpoint in process with and without the radar shield and homing, side by side.

    python -m study.shield_probe policies/wargame3-maddpg/policy.pt --agents 3
    python -m study.shield_probe CHECKPOINT --margins 0 150 250 --episodes 200
    python -m study.shield_probe CHECKPOINT --shield-version 1     # the first shield
    python -m study.shield_probe CHECKPOINT --margins 250 --homing 0 500 1000   # + homing

In-process (``LocalBackend``, no Zenoh), 32 worlds, layout seed 12345 as the evaluations use,
no exploration noise; for each shield margin (0: the actor alone) and terminal homing radius
(``agents.pilots.homing``; 0: off) the first ``--episodes`` episodes' success rate, steps,
arrivals, UAVs detected and collisions, and the share of UAV-ticks the homing flew, printed as
a table. Each row flies the actor with exactly those flight options (its decision interval
kept), whatever the checkpoint was trained with: ``acs-eval CHECKPOINT --flight actor
--shield M --homing H`` evaluates the same flight over the gateway.
"""

from __future__ import annotations

import sys

from tqdm import tqdm

from acs_bridge.local import LocalBackend
from agents.learn.checkpoint import CheckpointError
from agents.learn.flight import LOOKAHEAD_M, SHIELD_VERSIONS, FlightOptions
from agents.pilots.homing import TerminalHoming
from agents.pilots.learned import LearnedPolicy
from agents.pilots.options import with_options
from launch.cli import (
    command_parser,
    non_negative_float,
    non_negative_int,
    positive_float,
    positive_int,
)
from sim_server.config import load_scenario
from sim_server.engine import AcsEngine
from study.in_process import summary_in_process

COLUMNS = ("success_rate", "steps_per_episode", "arrivals_per_episode",
           "detections_per_episode", "collisions_per_episode")


def fly(checkpoint: str, agents: int, flight: FlightOptions, episodes: int, seed: int) -> dict:
    """Summary of ``episodes`` episodes of ``checkpoint``'s actor flown with ``flight``, plus
    ``homed_share``, the share of UAV-ticks the homing flew."""
    backend = LocalBackend(AcsEngine(load_scenario("wargame", agents=agents), n_worlds=32))
    info = backend.info.engine
    policy = LearnedPolicy.from_checkpoint(checkpoint, info)
    flight = flight.replace(action_repeat=policy.flight.action_repeat)
    flying = with_options(policy, info, train=False, flight=flight)
    homing = _find(flying, TerminalHoming)
    desc = (f"margin {flight.shield_margin_m:g} m, shield {flight.shield_version}, "
            f"homing {flight.homing_m:g} m")
    with tqdm(total=episodes, desc=desc, unit="ep", file=sys.stderr) as bar:
        report = summary_in_process(backend, flying, episodes, seed, bar.update)
    return {**report, "homed_share": homing.share if homing else 0.0}


def _find(policy: object, kind: type) -> object | None:
    """The first policy of type ``kind`` among ``policy`` and the ones it wraps."""
    while policy is not None:
        if isinstance(policy, kind):
            return policy
        policy = getattr(policy, "policy", None)
    return None


def main(argv: list[str] | None = None) -> int:
    """Entry point: print one row per margin and homing radius."""
    p = command_parser("python -m study.shield_probe", __doc__)
    p.add_argument("checkpoint")
    p.add_argument("--agents", type=positive_int, default=3, help="UAVs per world")
    p.add_argument("--margins", type=non_negative_float, nargs="+", default=[0.0, 250.0],
                   metavar="M", help="shield margins to fly, m (0: no shield)")
    p.add_argument("--episodes", type=positive_int, default=200, help="episodes per row")
    p.add_argument("--seed", type=non_negative_int, default=12345, help="layout seed")
    p.add_argument("--shield-version", type=int, choices=SHIELD_VERSIONS, default=2,
                   help="which shield (FlightOptions.shield_version)")
    p.add_argument("--lookahead", type=positive_float, default=LOOKAHEAD_M, metavar="M",
                   help="how far ahead a heading must be clear, m (shield_lookahead_m)")
    p.add_argument("--homing", type=non_negative_float, nargs="+", default=[0.0], metavar="M",
                   help="terminal homing radii to fly, m (homing_m; 0: off)")
    args = p.parse_args(argv)
    print("| shield margin (m) | homing (m) | " + " | ".join(COLUMNS) + " | homed_share |")
    print("|---:|---:|" + "---:|" * (len(COLUMNS) + 1))
    for margin in args.margins:
        for homing in args.homing:
            flight = FlightOptions(shield_margin_m=margin, shield_version=args.shield_version,
                                   shield_lookahead_m=args.lookahead, homing_m=homing)
            try:
                report = fly(args.checkpoint, args.agents, flight, args.episodes, args.seed)
            except (CheckpointError, ValueError) as exc:
                print(f"shield_probe: error: {exc}", file=sys.stderr)
                return 2
            print(f"| {margin:g} | {homing:g} | "
                  + " | ".join(f"{report[c]:.3f}" for c in (*COLUMNS, "homed_share")) + " |",
                  flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
