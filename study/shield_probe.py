"""Fly a checkpoint in process with and without the radar shield and homing, side by side.

    python -m study.shield_probe policies/wargame3-maddpg/policy.pt --agents 3
    python -m study.shield_probe CHECKPOINT --margins 0 150 250 --episodes 200
    python -m study.shield_probe CHECKPOINT --shield-version 1     # the first shield
    python -m study.shield_probe CHECKPOINT --margins 250 --homing 0 500 1000   # + homing
    python -m study.shield_probe CHECKPOINT --save OUT.pt --margins 250   # a copy flown
                                                      # with the shield (acs-eval it, ship it)

In-process (``LocalBackend``, no Zenoh), 32 worlds, layout seed 12345 as the evaluations use,
no exploration noise; for each shield margin (0: the policy alone) and terminal homing radius
(``agents.pilots.homing``; 0: off) the first ``--episodes`` episodes' success rate, steps,
arrivals, UAVs detected and collisions, and the share of UAV-ticks the homing flew, printed as
a table. What the policy was trained with does not change here: only how it is flown.
``--save`` writes a copy of the checkpoint whose hyperparameters carry ``shield_margin_m``
(the first margin) and ``homing_m`` (the first radius), so ``acs-eval``, ``acs-agent`` and the
main job fly it that way.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys

from tqdm import tqdm

from acs_bridge.local import LocalBackend
from agents.learn.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from agents.learn.hparams import SHIELD_VERSIONS
from agents.learn.registry import make_learner
from agents.pilots.homing import TerminalHoming
from agents.pilots.learned import LearnedPolicy
from agents.pilots.options import shield_for
from agents.pilots.shield import LOOKAHEAD_M
from sim_server.config import load_scenario
from sim_server.engine import AcsEngine
from study.in_process import fly_episodes

COLUMNS = ("success_rate", "steps_per_episode", "arrivals_per_episode",
           "detections_per_episode", "collisions_per_episode")


def fly(checkpoint: str, agents: int, margin: float, episodes: int, seed: int,
        version: int = 2, lookahead_m: float = LOOKAHEAD_M, homing_m: float = 0.0) -> dict:
    """Summary of ``episodes`` episodes of ``checkpoint`` flown with shield ``version`` of
    ``margin`` and ``lookahead_m`` and terminal homing within ``homing_m`` (0: off), plus
    ``homed_share``, the share of UAV-ticks the homing flew."""
    backend = LocalBackend(AcsEngine(load_scenario("wargame", agents=agents), n_worlds=32))
    info = backend.info.engine
    policy = LearnedPolicy.from_checkpoint(checkpoint, info)
    homing = TerminalHoming(policy, homing_m) if homing_m > 0 else None
    inner = homing or policy
    flying = shield_for(inner, margin, version, info, lookahead_m) if margin > 0 else inner
    desc = f"margin {margin:g} m, shield {version}, homing {homing_m:g} m"
    with tqdm(total=episodes, desc=desc, unit="ep", file=sys.stderr) as bar:
        report = fly_episodes(backend, flying, episodes, seed, bar.update)
    return {**report, "homed_share": homing.share if homing else 0.0}


def save_shielded(checkpoint: str, out: str, margin: float, version: int = 2,
                  lookahead_m: float = LOOKAHEAD_M, homing_m: float = 0.0) -> None:
    """Write ``checkpoint`` to ``out`` with ``shield_margin_m = margin``, ``shield_version =
    version``, ``shield_lookahead_m = lookahead_m`` and ``homing_m`` in its hyperparameters
    (weights unchanged; its meta records the source and the flight options)."""
    ckpt = load_checkpoint(checkpoint)
    hparams = dataclasses.replace(ckpt.hparams, shield_margin_m=margin, shield_version=version,
                                  shield_lookahead_m=lookahead_m, homing_m=homing_m)
    learner = make_learner(hparams, ckpt.learner.n_agents, ckpt.learner.obs_size)
    learner.load_state_dict(ckpt.learner.state_dict())
    save_checkpoint(out, learner, hparams,
                    {**ckpt.meta, "flown_from": str(checkpoint), "shield_margin_m": margin,
                     "shield_version": version, "shield_lookahead_m": lookahead_m,
                     **({"homing_m": homing_m} if homing_m else {})})


def main(argv: list[str] | None = None) -> int:
    """Entry point: print one row per margin."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("checkpoint")
    p.add_argument("--agents", type=int, default=3)
    p.add_argument("--margins", type=float, nargs="+", default=[0.0, 250.0])
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--seed", type=int, default=12345)
    p.add_argument("--shield-version", type=int, choices=SHIELD_VERSIONS, default=2,
                   help="which shield (Hyperparameters.shield_version; default 2)")
    p.add_argument("--lookahead", type=float, default=LOOKAHEAD_M, metavar="M",
                   help="how far ahead a heading must be clear, m (shield_lookahead_m)")
    p.add_argument("--homing", type=float, nargs="+", default=[0.0], metavar="M",
                   help="terminal homing radii to fly, m (homing_m; 0: off, the default)")
    p.add_argument("--save", default=None, metavar="OUT",
                   help="write a copy flown with the first margin and homing radius "
                        "instead of flying")
    args = p.parse_args(argv)
    finite = [*args.margins, *args.homing, args.lookahead]
    if (args.episodes < 1 or any(m < 0 for m in [*args.margins, *args.homing])
            or not args.lookahead > 0 or not all(math.isfinite(m) for m in finite)):
        p.error("--episodes and --lookahead must be positive, --margins and --homing finite "
                "and not negative")
    if args.save:
        try:
            save_shielded(args.checkpoint, args.save, args.margins[0], args.shield_version,
                          args.lookahead, args.homing[0])
        except (CheckpointError, ValueError) as exc:
            print(f"shield_probe: error: {exc}", file=sys.stderr)
            return 2
        print(f"wrote {args.save} (shield_margin_m={args.margins[0]:g}, "
              f"shield_version={args.shield_version}, homing_m={args.homing[0]:g})")
        return 0
    print("| shield margin (m) | homing (m) | " + " | ".join(COLUMNS) + " | homed_share |")
    print("|---:|---:|" + "---:|" * (len(COLUMNS) + 1))
    for margin in args.margins:
        for homing in args.homing:
            try:
                report = fly(args.checkpoint, args.agents, margin, args.episodes, args.seed,
                             args.shield_version, args.lookahead, homing)
            except (CheckpointError, ValueError) as exc:
                print(f"shield_probe: error: {exc}", file=sys.stderr)
                return 2
            print(f"| {margin:g} | {homing:g} | "
                  + " | ".join(f"{report[c]:.3f}" for c in (*COLUMNS, "homed_share")) + " |",
                  flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
