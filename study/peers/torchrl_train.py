"""Train TorchRL's MAPPO or MADDPG on our PettingZoo env, unchanged; export the actor.

    python -m study.peers.torchrl_train --algo mappo --minutes 30 --seed 0 --out runs/peers/mappo
    acs-demo --policy runs/peers/mappo/actor.ts --episodes 1000 --worlds 32 --seed 12345 \\
        --no-record --out runs/peers/mappo-eval

The env is ``AcsParallelEnv`` over Zenoh on a one-world server this script starts
(:mod:`study.peers.env`), wrapped by TorchRL's ``PettingZooWrapper`` (parallel) with a
``RewardSum``; the learners are the tutorials' recipes (:mod:`study.peers.recipes`). It runs
until ``--minutes`` of wall clock are spent (counted from the first collection; updates stop
at the limit, and a collection is not begun when the time left is shorter than the last one
took: there would be no time to learn from it) or ``--frames`` / ``--iterations`` are
reached. Every ``--progress-every`` seconds it prints a line: frames, frames/s, iterations,
updates, episodes and the mean episode reward (summed over the episode, averaged over
agents, mean of the last 100 episodes; rewards say how training goes, the evaluation's
metrics come from ``acs-evaluator``).

``OUT`` receives ``progress.jsonl`` (one JSON line per iteration, then a ``done`` line),
``settings.json`` (command, hyperparameters, versions) and, at the end or on Ctrl-C / SIGTERM,
``actor.ts``: the deterministic actor as TorchScript with its metadata
(``agents.pilots.external``), written atomically. ``acs-agent OUT/actor.ts`` flies it, so
``acs-demo --policy OUT/actor.ts`` evaluates it exactly as our checkpoints are evaluated.

Exit status: 0 with ``actor.ts`` written (budget reached, or stopped by a signal after at
least one iteration); 1 when training failed (the server died, the gateway refused a command)
or stopped before any iteration; 2 on bad flags or without TorchRL
(``pip install torchrl==0.15.0 tensordict==0.15.7``, or the ``peers`` extra).
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import shlex
import signal
import sys
import time
from collections import deque
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import IO, Any

import torch

from launch.atomic import write_bytes_atomic, write_json_atomic
from launch.cli import command_parser
from launch.output import say

PROG = "python -m study.peers.torchrl_train"
TESTED = {"torchrl": "0.15.0", "tensordict": "0.15.7"}
"""The versions the recipes were written against (the ``peers`` extra pins them)."""
INSTALL_HINT = "pip install torchrl==0.15.0 tensordict==0.15.7 (or: pip install -e '.[peers]')"
WINDOW = 100
"""Episodes in the progress lines' mean reward."""


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface."""
    p = command_parser(PROG, __doc__)
    p.add_argument("--algo", required=True, choices=("mappo", "maddpg"))
    p.add_argument("--minutes", type=float, default=30.0, help="wall-clock budget")
    p.add_argument("--frames", type=int, default=None,
                   help="also stop after this many frames (env steps)")
    p.add_argument("--iterations", type=int, default=None,
                   help="also stop after this many collect-and-learn iterations")
    p.add_argument("--frames-per-batch", type=int, default=None,
                   help="frames collected per iteration instead of the tutorial's (6,000 for "
                   "MAPPO, 1,000 for MADDPG): for quick checks, not for the comparison")
    p.add_argument("--seed", type=int, default=0, help="seed of torch, the env and the server")
    p.add_argument("--scenario", default="wargame", help="built-in scenario of the server")
    p.add_argument("--agents", type=int, default=3, help="UAVs (and targets)")
    p.add_argument("--out", type=Path, default=None,
                   help="output folder (default: runs/peers/<scenario><agents>-<algo>-s<seed>)")
    p.add_argument("--progress-every", type=float, default=30.0,
                   help="seconds between progress lines")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (as acs-trainer)")
    return p


def check_flags(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Exit 2 (``parser.error``) on values no run can have."""
    if not args.minutes > 0:
        parser.error("--minutes must be positive")
    for name in ("frames", "iterations", "agents", "threads", "frames_per_batch"):
        value = getattr(args, name)
        if value is not None and value < 1:
            parser.error(f"--{name.replace('_', '-')} must be at least 1")
    if args.progress_every < 0:
        parser.error("--progress-every must not be negative")


def library_versions() -> dict[str, str] | None:
    """Installed versions of torch, TorchRL and tensordict; None without TorchRL."""
    try:
        import tensordict  # noqa: F401 - imported to prove it works, not only that it is there
        import torchrl  # noqa: F401
    except ImportError:
        return None
    versions = {name: importlib.metadata.version(name) for name in TESTED}
    return {"torch": torch.__version__, **versions}


@dataclass
class Budget:
    """When a run stops: wall clock from :meth:`start`, and optional frame/iteration caps."""

    seconds: float
    frames: int | None = None
    iterations: int | None = None
    started: float = field(default=0.0)

    def start(self) -> None:
        """Start the clock."""
        self.started = time.monotonic()

    def elapsed(self) -> float:
        """Seconds since :meth:`start`."""
        return time.monotonic() - self.started

    def fraction(self, frames: int, iterations: int) -> float:
        """How much of the budget is spent, 0..1 (the largest of its parts)."""
        parts = [self.elapsed() / self.seconds]
        if self.frames is not None:
            parts.append(frames / self.frames)
        if self.iterations is not None:
            parts.append(iterations / self.iterations)
        return min(1.0, max(parts))

    def out_of_time(self, needed_s: float = 0.0) -> bool:
        """Whether the wall clock is spent, or would be after ``needed_s`` more seconds."""
        return self.elapsed() + needed_s >= self.seconds


class Returns:
    """Episode returns of finished episodes, from the collector's batches."""

    def __init__(self, group: str, window: int = WINDOW) -> None:
        self.group = group
        self.episodes = 0
        self.recent: deque[float] = deque(maxlen=window)

    def add(self, batch: Any) -> None:
        """Count the episodes that end in ``batch``; keep their returns (mean over agents)."""
        done = batch.get(("next", "done")).reshape(-1)
        if not bool(done.any()):
            return
        summed = batch.get(("next", self.group, "episode_reward"))   # (T, N, 1)
        for value in summed[done].mean(dim=(-2, -1)).tolist():
            self.recent.append(float(value))
            self.episodes += 1

    def mean(self) -> float | None:
        """Mean return of the recent episodes (None before the first)."""
        return round(sum(self.recent) / len(self.recent), 3) if self.recent else None


def progress_text(algo: str, row: dict[str, Any]) -> str:
    """One human progress line from a progress row."""
    reward = "n/a" if row["mean_reward"] is None else f"{row['mean_reward']:.1f}"
    return (f"torchrl {algo}: {row['elapsed_s'] / 60:.1f} min, {row['frames']} frames "
            f"({row['frames_per_s']:.0f}/s), {row['iterations']} iterations, "
            f"{row['updates']} updates, {row['episodes']} episodes, mean episode reward "
            f"{reward} (last {WINDOW})")


class Interrupts:
    """The handler of SIGINT and SIGTERM: the run stops at once (``KeyboardInterrupt``) and
    writes its actor. It remembers the signal: TorchRL code the interrupt lands in can raise
    an error of its own on the way out (a ``tensordict`` context manager unwinding mid-update
    raises ``RuntimeError``), which is then the signal's doing, not a failed training."""

    def __init__(self) -> None:
        self.received: str | None = None
        """Name of the first signal received (None: none yet)."""

    def __call__(self, signum: int, _frame: object) -> None:
        """Remember the signal and interrupt whatever runs."""
        self.received = self.received or signal.Signals(signum).name
        raise KeyboardInterrupt(self.received)

    def install(self) -> None:
        """Handle SIGINT and SIGTERM with this object."""
        for which in (signal.SIGINT, signal.SIGTERM):
            signal.signal(which, self)


INTERRUPTS = Interrupts()
"""This process's signal handler (installed by :func:`main`)."""


@dataclass
class Run:
    """One training run's counters and how it ended."""

    budget: Budget
    frames: int = 0
    iterations: int = 0
    stopped: str = "budget"
    """What ended it: ``budget`` or ``signal SIGINT`` / ``signal SIGTERM``."""
    failure: str | None = None
    last_batch: Any = None
    """The last collected batch (its observations check the exported actor)."""

    def row(self, event: str, recipe: Any, returns: Returns, **extra: Any) -> dict[str, Any]:
        """A progress row (``progress.jsonl``)."""
        elapsed = self.budget.elapsed()
        return {"event": event, "elapsed_s": round(elapsed, 1), "frames": self.frames,
                "iterations": self.iterations, "updates": recipe.updates,
                "episodes": returns.episodes, "mean_reward": returns.mean(),
                "frames_per_s": round(self.frames / max(elapsed, 1e-9), 1), **extra}


def learn_until_done(run: Run, recipe: Any, returns: Returns, progress: IO[str],
                     progress_every_s: float, algo: str) -> None:
    """Collect and learn until the budget is spent or a signal comes; rows as it goes."""
    last_line = collected = time.monotonic()
    try:
        for batch in recipe.collector:
            learning = time.monotonic()
            run.frames += batch.numel()
            returns.add(batch)
            losses = recipe.learn(batch, run.budget.fraction(run.frames, run.iterations),
                                  run.budget.out_of_time)
            run.iterations += 1
            run.last_batch = batch
            collect_s = learning - collected
            row = run.row("progress", recipe, returns, collect_s=round(collect_s, 2),
                          learn_s=round(time.monotonic() - learning, 2),
                          **{k: round(v, 6) for k, v in losses.items()})
            progress.write(json.dumps(row) + "\n")
            progress.flush()
            if time.monotonic() - last_line >= progress_every_s:
                say(progress_text(algo, row))
                last_line = time.monotonic()
            if (run.budget.fraction(run.frames, run.iterations) >= 1.0
                    or run.budget.out_of_time(collect_s)):   # no time to learn from another
                break
            collected = time.monotonic()
    except KeyboardInterrupt as exc:
        run.stopped = f"signal {INTERRUPTS.received or str(exc) or 'SIGINT'}"
    except Exception as exc:
        if INTERRUPTS.received:     # raised while unwinding from the signal (class doc)
            run.stopped = f"signal {INTERRUPTS.received}"
        elif isinstance(exc, (RuntimeError, TimeoutError)):  # GatewayError, NewRunError, ...
            run.failure = f"training failed: {type(exc).__name__}: {exc}"
        else:
            raise
    finally:
        try:
            recipe.collector.shutdown()
        except Exception:
            if not INTERRUPTS.received:
                raise


def train(args: argparse.Namespace, out: Path, versions: dict[str, str]) -> int:
    """Run the training and write the outputs; the exit status."""
    from torchrl.envs import RewardSum, TransformedEnv
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    from agents.learn.checkpoint import meta_from_info
    from agents.pilots.external import ACTION_FIELDS, save_actor
    from study.peers.env import served_env
    from study.peers.recipes import RECIPES

    torch.manual_seed(args.seed)
    run = Run(Budget(args.minutes * 60, args.frames, args.iterations))
    setup_start = time.monotonic()
    with served_env(args.scenario, args.agents, args.seed) as pz_env, \
            (out / "progress.jsonl").open("w", encoding="utf-8") as progress:
        info = pz_env.backend.info.engine
        base = PettingZooWrapper(env=pz_env, seed=args.seed)
        env = TransformedEnv(base, RewardSum(in_keys=base.reward_keys,
                                             reset_keys=["_reset"] * len(base.group_map)))
        kind = RECIPES[args.algo]
        settings = kind.settings_class()
        if args.frames_per_batch is not None:
            settings = replace(settings, frames_per_batch=args.frames_per_batch)
        recipe = kind(env, settings)
        returns = Returns(recipe.group)
        write_json_atomic(out / "settings.json", {
            "command": shlex.join([*PROG.split(), *sys.argv[1:]]), "algo": args.algo,
            "library": "torchrl", "versions": versions, "seed": args.seed,
            "minutes": args.minutes, "frames": args.frames, "iterations": args.iterations,
            "settings": recipe.settings_dict(), "engine": meta_from_info(info)})
        say(f"torchrl {args.algo}: {info.scenario}, {info.n_agents} UAVs, observations of "
            f"{info.obs_size}, {recipe.frames_per_batch} frames per iteration; setup "
            f"{time.monotonic() - setup_start:.1f}s; training for {args.minutes:g} min")
        run.budget.start()
        learn_until_done(run, recipe, returns, progress, args.progress_every, args.algo)
        if run.last_batch is not None:
            training = {"frames": run.frames, "iterations": run.iterations,
                        "updates": recipe.updates, "episodes": returns.episodes,
                        "wall_s": round(run.budget.elapsed(), 1), "stopped": run.stopped}
            meta = {"algo": args.algo, "library": "torchrl", "versions": versions,
                    "action_fields": list(ACTION_FIELDS), "seed": args.seed,
                    "settings": recipe.settings_dict(), "training": training,
                    **meta_from_info(info)}
            actor = recipe.exported(run.last_batch.get(recipe.obs_key)[-256:].float())
            write_bytes_atomic(out / "actor.ts", save_actor(actor, meta))
        elif run.failure is None:
            run.failure = "stopped before the first iteration ended: no actor written"
        end = run.row("done", recipe, returns, stopped=run.stopped, failure=run.failure)
        progress.write(json.dumps(end) + "\n")
    say(progress_text(args.algo, end))
    if run.failure is not None:
        print(f"{PROG}: error: {run.failure}", file=sys.stderr)
        return 1
    actor_path = out / "actor.ts"
    say(f"actor: {actor_path} (stopped by {run.stopped}); evaluate it with: acs-demo --policy "
        f"{actor_path} --episodes 1000 --worlds 32 --seed 12345 --no-record --out {out / 'eval'}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point."""
    parser = build_parser()
    args = parser.parse_args(argv)
    check_flags(parser, args)
    versions = library_versions()
    if versions is None:
        print(f"{PROG}: error: TorchRL is not installed: {INSTALL_HINT}", file=sys.stderr)
        return 2
    untested = [f"{name} {versions[name]}" for name, want in TESTED.items()
                if versions[name] != want]
    if untested:
        print(f"{PROG}: warning: written for torchrl {TESTED['torchrl']} and tensordict "
              f"{TESTED['tensordict']}, found {', '.join(untested)}", file=sys.stderr)
    out = args.out or Path("runs/peers") / f"{args.scenario}{args.agents}-{args.algo}-s{args.seed}"
    out.mkdir(parents=True, exist_ok=True)
    INTERRUPTS.install()
    torch.set_num_threads(args.threads)
    try:
        return train(args, out, versions)
    except KeyboardInterrupt:   # while the server starts: nothing trained, nothing to write
        print(f"{PROG}: interrupted before training began", file=sys.stderr)
        return 130
    except (RuntimeError, TimeoutError, ValueError) as exc:   # no server, a wrong env
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
