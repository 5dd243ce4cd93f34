"""``acs-trainer``: learn a policy (MADDPG, fast-MARDPG, any ``--algo``) from a simulation's frames.

    acs-trainer --sim train --algo mardpg --out runs/w3 --minutes 30 --set batch_size=512

It only reads frames (as an observer: the ``monitor`` key, gaps refilled from the server's
history; a server restart is a gap, so no transition spans two runs; ``lost_frames`` in the
progress lines counts what could not be recovered) and ``info``, rebuilds transitions from
them (:mod:`agents.learn.experience`), and learns online: after ``warmup_steps``
transitions, ``updates_per_step`` updates every ``update_every`` ticks. When updates are
slower than the simulation, the trainer does not fall behind the stream: at most
``2 * max(updates_per_step, publish_every)`` updates stay owed and the rest are dropped
(counted as ``dropped_updates``; the realised ratio is ``updates / ticks`` in the progress
lines); with ``--pace`` (as ``acs-train`` runs it) the agent is asked to pace acting to
the updates instead (``pace_ticks`` of the weights message), so nothing is dropped.
Every ``--publish-every`` updates it publishes the actors on ``acs/<sim>/weights``
(BLOCK) with the scheduled exploration std; see docs/training.md. It writes
``OUT/policy.pt`` atomically every ``--checkpoint-every`` seconds and at exit (limits
reached, SIGINT/SIGTERM, silent server). A stdout whose reader is gone (its launcher killed)
only ends the progress lines: training goes on to the final checkpoint.

Several simulations (``--sim a,b,c`` or ``--sim`` repeated; scale-out, docs/deploy.md): one
client per sim on one Zenoh session, one :class:`~agents.learn.experience.ExperienceBuilder` per
sim sharing the replay buffer (each owning its sims' worlds, so transitions of different
(sim, world) pairs never mix), and the same weights published on every ``acs/<sim>/weights``
(each message names its sim), so agents need no change. The engines must agree on agents,
observation layout and speed range. ``ticks`` counts frames of all sims; with ``--pace``
each agent's ``pace_ticks`` is divided by the number of sims, and the exploration schedule
runs on ``ticks`` over the number of sims (each agent's own acting steps).
``ACS_TRAIN_SET`` (environment; ``KEY=VALUE`` items separated by commas or spaces) adds
``--set`` overrides before the command line's, for launchers such as compose.yaml.

``--device cuda`` (or ``auto``: CUDA where torch sees it) puts the learner on the GPU: its
networks, optimiser states, every sampled batch and the updates; the replay buffer stays in
host memory, and the weights it publishes and checkpoints are CPU arrays.

``--resume CKPT`` continues a run: weights, targets, optimisers, update count and counters
(ticks for the noise schedule, episodes, weights version). The replay buffer is not saved:
a resumed run refills it (``warmup_steps`` again) before it updates.

stdout carries ``trainer: ready`` once subscribed, then one JSON object per line:
``{"event": "progress" | "checkpoint" | "done", ...}`` with ticks, transitions, episodes,
mean_reward, arrivals, detections, updates, updates_per_s, weights_version, noise_std, losses.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from acs_bridge.client import Client, GatewayTimeoutError, IncompatibleRunError
from acs_bridge.lifecycle import stop_on_signals
from acs_bridge.messages import Frame, weights_to_bytes
from acs_bridge.metrics import start_exporter
from acs_bridge.session import (
    RouterUnreachableError,
)
from acs_bridge.zenoh_config import zenoh_options
from agents.learn.checkpoint import (
    CheckpointError,
    check_compatible,
    load_checkpoint,
    meta_from_info,
    save_checkpoint,
)
from agents.learn.device import pick_device
from agents.learn.flight import FlightOptions
from agents.learn.hparams import Hyperparameters
from agents.learn.learner import Learner
from agents.learn.overrides import parse_sets, resolve
from agents.learn.registry import DEFAULT_ALGO, learner_names, make_learner
from agents.pilots.learned import weights_config
from apps.sim_feeds import SimFeed, env_sets, make_feeds, open_clients, sim_ids
from apps.trainer_metrics import TRAINER_SERIES, trainer_metrics
from launch.cli import (
    DEFAULT_SIM,
    SIM_ENV,
    add_connect_timeout,
    add_connection,
    add_device,
    add_idle_timeout,
    add_log_level,
    add_metrics,
    add_out,
    command_parser,
    idle_limit,
    positive_float,
    positive_int,
)
from launch.heap import HeapRelease
from launch.logs import setup_logging
from launch.output import say
from launch.output_claim import OutputInUseError, claim_outputs
from launch.stack import READY_LINES, TRAINER

log = logging.getLogger("acs.trainer")

READY_LINE = READY_LINES[TRAINER]
"""Printed on stdout once subscribed and the initial weights are published."""

COUNTERS = ("ticks", "transitions", "episodes", "weights_version", "train_seconds")
"""Counters kept in a checkpoint's meta and continued by ``--resume``."""


@dataclass
class TrainerOptions:
    """How long to train and how often to publish, save and report."""

    checkpoint: Path
    """Where the checkpoint goes (its JSON sidecar next to it)."""
    minutes: float | None = None
    """Stop after this many minutes of this run."""
    updates: int | None = None
    """Stop after this many updates in this run."""
    publish_every: int = 10
    """Publish the actors every this many updates."""
    checkpoint_every_s: float = 60.0
    """Seconds between checkpoints."""
    progress_every_s: float = 2.0
    """Seconds between progress lines."""
    idle_timeout_s: float | None = 60.0
    """Stop when no frame arrives for this long (None: never)."""
    pace: bool = False
    """Ask the training agent to pace acting to the updates (``pace_ticks`` of the weights)."""
    flight: FlightOptions = field(default_factory=FlightOptions)
    """How the training agent flies the actors (sent with the weights, saved with the
    checkpoint); its ``action_repeat`` folds ticks into decisions."""
    extra_meta: dict[str, Any] = field(default_factory=dict)
    """Keys added to every checkpoint's meta (command line, scenario source...)."""


def emit(event: str, **values: Any) -> None:
    """Print one JSON progress line on stdout; if its reader is gone (a killed launcher),
    stop printing and keep training to the final checkpoint (:func:`launch.output.say`)."""
    say(json.dumps({"event": event, **values}))


class Trainer:
    """The online learning loop over the frame streams of one or more simulations."""

    def __init__(self, clients: list[Client], learner: Learner, opts: TrainerOptions,
                 counters: dict[str, Any] | None = None) -> None:
        counters = counters or {}
        self.client, self.learner, self.opts = clients[0], learner, opts
        self.hp: Hyperparameters = learner.hparams
        self.feeds = make_feeds(clients, learner, int(counters.get("episodes", 0)),
                                opts.flight.action_repeat)
        self.replay = self.feeds[0].builder.replay
        self.rng = np.random.default_rng([self.hp.seed, learner.updates])
        self.ticks = int(counters.get("ticks", 0))
        self.transitions0 = int(counters.get("transitions", 0))
        self.version = int(counters.get("weights_version", -1))
        self.seconds0 = float(counters.get("train_seconds", 0.0))
        self.start = time.monotonic()
        self.updates0 = learner.updates
        self.owed, self.dropped = 0, 0
        self.learning = False
        """Whether warmup is over (updates are owed)."""
        self.losses: dict[str, float] = {}
        self._taught = (0, 0)
        """Teacher corrections and labels counted at the last progress line."""
        self.metrics = trainer_metrics()
        """What ``acs-trainer --metrics`` serves, updated with every progress line."""

    def pace_ticks(self) -> int:
        """Ticks the agent may act per weights version: the ratio the hyperparameters set,
        once updates run (0 during warmup or without pacing)."""
        hp = self.hp
        if not self.opts.pace or not self.learning:
            return 0
        return max(1, round(self.opts.publish_every * hp.update_every / hp.updates_per_step
                            / len(self.feeds)))

    @property
    def acting_steps(self) -> int:
        """Steps each sim's agent has acted, the clock of the exploration schedule: ticks of
        all sims over their number, so that every agent explores on the same schedule however
        many sims feed the trainer."""
        return self.ticks // len(self.feeds)

    def publish(self) -> None:
        """Publish the actors as the next weights version."""
        self.version += 1
        arrays = self.learner.actor_arrays()
        config = weights_config(self.learner, self.opts.flight)
        std, pace = self.hp.exploration_std(self.acting_steps), self.pace_ticks()
        for feed in self.feeds:
            feed.publisher.publish(weights_to_bytes(
                feed.client.sim, self.version, self.learner.algo, arrays, std, config, pace))

    @property
    def transitions(self) -> int:
        """Transitions stored in this run, over all sims."""
        return sum(f.builder.transitions for f in self.feeds)

    def ingest(self, feed: SimFeed, frame: Frame) -> None:
        """Store a frame's transitions and owe the updates its tick calls for."""
        self.ticks += 1
        feed.stats.add(frame)
        feed.builder.add(frame)
        if not self.learning and self.transitions >= self.hp.warmup_steps:
            self.learning = True
            if self.opts.pace:
                self.publish()   # pacing starts with the first update, not later
        if self.learning and self.ticks % self.hp.update_every == 0:
            self.owed += self.hp.updates_per_step
            cap = 2 * max(self.hp.updates_per_step, self.opts.publish_every)
            if self.owed > cap:
                self.dropped += self.owed - cap
                self.owed = cap

    def update_once(self) -> None:
        """One update on a sampled batch; publish when due."""
        batch = self.replay.sample(self.learner.samples_per_update, self.rng)
        self.losses = self.learner.update(batch)
        self.owed -= 1
        if self.learner.updates % self.opts.publish_every == 0:
            self.publish()

    def counters(self) -> dict[str, Any]:
        """Counters for checkpoints and progress lines (cumulative over resumed runs)."""
        return {"ticks": self.ticks, "transitions": self.transitions0 + self.transitions,
                "episodes": sum(f.stats.episodes for f in self.feeds),
                "weights_version": self.version,
                "train_seconds": round(self.seconds0 + time.monotonic() - self.start, 2)}

    def save(self) -> Path:
        """Write the checkpoint atomically, with the engine facts and counters in meta."""
        meta = {**meta_from_info(self.client.info.engine),
                "n_worlds": self.client.info.engine.n_worlds,
                "sims": [f.client.sim for f in self.feeds], **self.opts.extra_meta,
                **self.counters()}
        path = save_checkpoint(self.opts.checkpoint, self.learner, self.hp, meta,
                               self.opts.flight)
        emit("checkpoint", path=str(path), updates=self.learner.updates)
        return path

    def progress(self, event: str = "progress") -> None:
        """Emit one progress line."""
        loss = {k: round(self.losses[k], 5) for k in ("critic_loss", "actor_loss")
                if k in self.losses}
        snaps = [f.stats.snapshot(self.learner.updates) for f in self.feeds]
        per_sim = {f.client.sim: {"transitions": f.builder.transitions,
                                  "episodes": f.stats.episodes,
                                  "mean_reward": snap["mean_reward"],
                                  "runs": len(f.client.runs),
                                  "lost_frames": f.client.lost_frames}
                   for f, snap in zip(self.feeds, snaps, strict=True)}
        taught = {}
        counts = (sum(f.builder.corrected for f in self.feeds),
                  sum(f.builder.labelled for f in self.feeds))
        corrected, labelled = (now - before for now, before in zip(counts, self._taught,
                                                                   strict=True))
        self._taught = counts
        if labelled:   # share of the UAV-steps since the last line the teacher corrected
            taught["teacher_corrected"] = round(corrected / labelled, 4)
        line = {**snaps[0], **self.counters(), **taught, "sims": per_sim,
                "updates": self.learner.updates, "dropped_updates": self.dropped,
                "noise_std": round(self.hp.exploration_std(self.acting_steps), 4),
                "buffer": len(self.replay),
                "elapsed_s": round(time.monotonic() - self.start, 1),
                "lost_frames": sum(f.client.lost_frames for f in self.feeds), **loss}
        for name, key, _, _ in TRAINER_SERIES:
            if isinstance(line.get(key), int | float):
                self.metrics.set(name, line[key])
        emit(event, **line)

    def done(self) -> bool:
        """Whether the run's minutes or updates are used up."""
        o = self.opts
        return ((o.minutes is not None and time.monotonic() - self.start >= o.minutes * 60)
                or (o.updates is not None and self.learner.updates - self.updates0 >= o.updates))

    def _drain(self) -> bool:
        """Ingest every queued frame of every sim (waiting up to 50 ms in all when no update
        is owed); False if none came."""
        got = False
        wait = 0.0 if self.owed else 0.05 / len(self.feeds)
        for feed in self.feeds:
            frame = feed.client.next_frame(timeout_s=wait)
            while frame is not None:
                got = True
                self.ingest(feed, frame)
                frame = feed.client.next_frame(timeout_s=0.0)
        return got

    def run(self, stop: threading.Event) -> None:
        """Learn until a limit, a stop request or a silent server; checkpoint at the end."""
        self.publish()
        say(READY_LINE)
        heap = HeapRelease()   # freed frames of a backlog must not stay resident
        last_frame = last_save = last_report = time.monotonic()
        while not stop.is_set() and not self.done():
            heap.maybe()
            for feed in self.feeds:
                feed.publisher.serve()
            now = time.monotonic()
            if self._drain():
                last_frame = now
            elif (self.opts.idle_timeout_s is not None
                  and now - last_frame >= self.opts.idle_timeout_s):
                log.info("no frame for %.0fs; stopping", self.opts.idle_timeout_s)
                break
            if self.owed > 0:
                self.update_once()
            if now - last_report >= self.opts.progress_every_s:
                self.progress()
                last_report = now
            if now - last_save >= self.opts.checkpoint_every_s:
                self.save()
                last_save = now
        self.save()
        self.progress("done")


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface of ``acs-trainer``."""
    p = command_parser("acs-trainer", __doc__)
    p.add_argument("--sim", action="append", default=None, metavar="ID",
                   help=f"simulation id(s) to learn from: a,b,c or repeated (env {SIM_ENV}; "
                   f"default: {DEFAULT_SIM})")
    add_connection(p)
    add_connect_timeout(p)
    p.add_argument("--algo", choices=learner_names(), default=DEFAULT_ALGO,
                   help="learner (agents.learn.registry)")
    add_out(p, "the run folder (OUT/policy.pt)", Path("runs/train"))
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="set a hyperparameter or a flight option (repeatable; unknown keys "
                   "refused)")
    p.add_argument("--resume", type=Path, default=None, help="continue from this checkpoint")
    p.add_argument("--minutes", type=positive_float, default=None,
                   help="stop after this many minutes")
    p.add_argument("--updates", type=positive_int, default=None,
                   help="stop after this many updates")
    p.add_argument("--publish-every", type=positive_int, default=10,
                   help="updates between publications")
    p.add_argument("--checkpoint-every", type=positive_float, default=60.0, metavar="SECONDS",
                   help="seconds between checkpoints")
    p.add_argument("--progress-every", type=positive_float, default=2.0, metavar="SECONDS",
                   help="seconds between progress lines")
    add_idle_timeout(p, 60.0, "no frame has come")
    p.add_argument("--scenario-source", default=None,
                   help="scenario name or file the server was started with (kept in meta)")
    p.add_argument("--pace", action=argparse.BooleanOptionalAction, default=False,
                   help="ask the training agent to pace acting to the updates")
    p.add_argument("--threads", type=positive_int, default=1, help="torch CPU threads")
    add_device(p)
    add_metrics(p, "updates, updates per second, replay size, transitions, episodes")
    add_log_level(p)
    return p


def build_learner(args: argparse.Namespace, client: Client
                  ) -> tuple[Learner, FlightOptions, dict[str, Any]]:
    """A fresh learner, or the resumed one and its counters, with the flight options it
    trains with, on the ``--device`` asked for; raises on unfit input."""
    info = client.info.engine
    device = pick_device(args.device)
    log.info("learner on %s", device)
    overrides = parse_sets([*env_sets(), *args.set])
    if args.resume is None:
        hp, flight = resolve(args.algo, overrides)
        return (make_learner(hp, info.n_agents, info.obs_size, device, info.observation),
                flight, {})
    ckpt = load_checkpoint(args.resume)
    check_compatible(ckpt.meta, info)
    hp, flight = resolve(args.algo, overrides, ckpt.hparams.to_dict(), ckpt.flight.to_dict())
    learner = make_learner(hp, info.n_agents, info.obs_size, device, info.observation)
    learner.load_state_dict(ckpt.learner.state_dict())
    counters = {k: ckpt.meta[k] for k in COUNTERS if k in ckpt.meta}
    log.info("resuming %s at update %d", args.resume, learner.updates)
    return learner, flight, counters


def _run(args: argparse.Namespace, clients: list[Client], argv: list[str] | None,
         stop: threading.Event) -> int:
    """Build the learner for ``clients`` and train until done; the exit status."""
    try:
        learner, flight, counters = build_learner(args, clients[0])
        extra = {"scenario_source": args.scenario_source or clients[0].info.engine.scenario,
                 "command": [Path(sys.argv[0]).name, *(argv or sys.argv[1:])]}
        opts = TrainerOptions(
            args.out / "policy.pt", minutes=args.minutes, updates=args.updates,
            publish_every=args.publish_every, checkpoint_every_s=args.checkpoint_every,
            progress_every_s=args.progress_every, idle_timeout_s=idle_limit(args.idle_timeout),
            pace=args.pace, flight=flight, extra_meta=extra)
        trainer = Trainer(clients, learner, opts, counters)
    except (CheckpointError, ValueError) as exc:
        print(f"acs-trainer: error: {exc}", file=sys.stderr)
        return 2
    try:
        exporter = start_exporter("acs-trainer", trainer.metrics, args.metrics)
    except OSError:
        return 2
    try:
        trainer.run(stop)
    except IncompatibleRunError as exc:
        trainer.save()
        print(f"acs-trainer: error: {exc}", file=sys.stderr)
        return 1
    finally:
        for feed in trainer.feeds:
            feed.publisher.close()
        if exporter is not None:
            exporter.shutdown()
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``acs-trainer``."""
    args = build_parser().parse_args(argv)
    setup_logging(args)
    torch.set_num_threads(max(1, args.threads))
    stop = stop_on_signals()
    with contextlib.ExitStack() as stack:
        try:
            stack.enter_context(claim_outputs(args.out))
            clients = open_clients(stack, sim_ids(args.sim), args.connect,
                                   zenoh_options(args), args.connect_timeout)
        except (GatewayTimeoutError, RouterUnreachableError, ValueError,
                OutputInUseError) as exc:
            print(f"acs-trainer: error: {exc}", file=sys.stderr)
            return 2
        return _run(args, clients, argv, stop)


EXIT_CODES = {0: "trained to its limit, a signal or an idle server; checkpoint written",
              1: "the server's run changed under it (checkpoint written)",
              2: "could not start: bad flags or settings, no server, an unfit checkpoint, or "
                 "--out written by another live run"}
"""What each exit status of ``acs-trainer`` means."""


if __name__ == "__main__":
    sys.exit(main())
