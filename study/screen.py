"""Screen learner settings in process: train on the built-in engine without Zenoh, then fly the
actor alone.

    python -m study.screen --set teacher_shield_m=250 --updates 8000
    python -m study.screen --algo mardpg --scenario wargame_po --minutes 10

The trainer's own path (the :class:`~agents.learn.experience.ExperienceBuilder` rebuilding
transitions from frames, the learner's replay and updates, exploration noise on the decay
schedule, a teacher when the settings name one) runs in one process on a ``LocalBackend``: a
tick is acted, stepped and stored, and ``updates_per_step`` updates follow every
``update_every`` ticks after the warm-up, with no pacing to wait for. It is a research tool
for comparing settings quickly and at equal updates, not how the results of docs/results.md
are trained (``acs-train`` through the gateway is). At the end the noise-free actor flies
``--episodes`` episodes alone (no shield, no homing) on ``--eval-seed`` layouts, a seed kept
apart from the evaluation's and from the one never used in tuning; it prints one JSON line.
"""

from __future__ import annotations

import json
import sys
import time
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from acs_bridge.local import LocalBackend
from agents.learn.action_map import to_command
from agents.learn.experience import ExperienceBuilder
from agents.learn.overrides import parse_sets, resolve
from agents.learn.registry import DEFAULT_ALGO, learner_names, make_learner
from agents.pilots.learned import LearnedPolicy
from agents.pilots.teacher import RuleTeacher
from launch.cli import command_parser, non_negative_int, positive_float, positive_int
from sim_server.config import load_scenario
from sim_server.engine import AcsEngine
from study.in_process import summary_in_process

SCREEN_SEED = 4242
"""Layout seed of the screening evaluations (neither the evaluation's 12345 nor the seed
kept for the final unseen-layout check)."""


def train(algo: str, sets: list[str], scenario: str, agents: int, worlds: int, seed: int,
          updates: int | None, minutes: float | None, bar: bool = True) -> tuple[Any, dict]:
    """Train in process until ``updates`` updates or ``minutes`` have passed; the learner and
    what the run did (ticks, updates, seconds)."""
    hp = resolve(algo, {"seed": seed, **parse_sets(sets)}).hparams
    backend = LocalBackend(AcsEngine(load_scenario(scenario, agents=agents), n_worlds=worlds))
    info = backend.info.engine
    learner = make_learner(hp, info.n_agents, info.obs_size, observation=info.observation)
    teacher = (RuleTeacher(info, hp.teacher_shield_m, hp.teacher_homing_m)
               if hp.teaches else None)
    builder = ExperienceBuilder(learner, info, teacher=teacher)
    rng = np.random.default_rng([seed, 1])
    frame = backend.reset(seed=seed)
    builder.add(frame)
    state = learner.initial_state(worlds)
    start, ticks = time.monotonic(), 0
    deadline = None if minutes is None else start + 60 * minutes
    progress = tqdm(total=updates, unit="upd", disable=not bar, file=sys.stderr)
    while ((updates is None or learner.updates < updates)
           and (deadline is None or time.monotonic() < deadline)):
        state = learner.reset_state(state, frame.state.reset)
        actions, state = learner.act(np.array(frame.state.obs), state,
                                     hp.exploration_std(ticks), rng)
        frame = backend.step(*to_command(actions, info.v_min, info.v_max))
        builder.add(frame)
        ticks += 1
        if builder.transitions >= hp.warmup_steps and ticks % hp.update_every == 0:
            for _ in range(hp.updates_per_step):
                learner.update(builder.replay.sample(learner.samples_per_update, rng))
                progress.update(1)
    progress.close()
    return learner, {"ticks": ticks, "updates": learner.updates,
                     "seconds": round(time.monotonic() - start, 1),
                     "teacher_corrected": round(builder.corrected / builder.labelled, 4)
                     if builder.labelled else None}


def fly_alone(learner: Any, scenario: str, agents: int, episodes: int, seed: int) -> dict:
    """The noise-free actor alone over ``episodes`` episodes of ``seed``'s layouts."""
    backend = LocalBackend(AcsEngine(load_scenario(scenario, agents=agents), n_worlds=32))
    return summary_in_process(backend, LearnedPolicy(learner, backend.info.engine),
                              episodes, seed)


def main(argv: list[str] | None = None) -> int:
    """Entry point: train, fly alone, print one JSON line."""
    p = command_parser("python -m study.screen", __doc__)
    p.add_argument("--algo", choices=learner_names(), default=DEFAULT_ALGO)
    p.add_argument("--scenario", default="wargame", help="the task flown at the end")
    p.add_argument("--train-scenario", default=None, metavar="TOML",
                   help="train on this scenario file instead (the same task, other rewards)")
    p.add_argument("--agents", type=positive_int, default=3)
    p.add_argument("--worlds", type=positive_int, default=32)
    p.add_argument("--seed", type=non_negative_int, default=0)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a hyperparameter (repeatable)")
    p.add_argument("--updates", type=positive_int, default=None, help="update budget")
    p.add_argument("--minutes", type=positive_float, default=None, help="wall-clock budget")
    p.add_argument("--episodes", type=positive_int, default=200, help="evaluation episodes")
    p.add_argument("--eval-seed", type=non_negative_int, default=SCREEN_SEED)
    p.add_argument("--threads", type=positive_int, default=1, help="torch CPU threads")
    args = p.parse_args(argv)
    if args.updates is None and args.minutes is None:
        p.error("give --updates or --minutes")
    torch.set_num_threads(args.threads)
    try:
        learner, did = train(args.algo, args.set, args.train_scenario or args.scenario,
                             args.agents, args.worlds,
                             args.seed, args.updates, args.minutes)
    except ValueError as exc:
        print(f"screen: error: {exc}", file=sys.stderr)
        return 2
    report = fly_alone(learner, args.scenario, args.agents, args.episodes, args.eval_seed)
    keys = ("success_rate", "steps_per_episode", "arrivals_per_episode",
            "detections_per_episode")
    print(json.dumps({"algo": args.algo, "sets": args.set, "seed": args.seed,
                      "train_scenario": args.train_scenario, **did,
                      **{k: round(report[k], 4) for k in keys}}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
