"""Trainer throughput: updates per second of each learner, and the share of its time in them.

Per tick, a trainer (:mod:`apps.trainer`) decodes a frame, ingests it (the experience
builder, whose actors observe the stream to rebuild their states, and the episode
statistics), then, online as ``acs-train`` runs it (``update_every`` = ``updates_per_step``
= 1), samples a batch, updates, and every ``publish_every`` updates encodes the actors as a
``weights`` message. This module makes exactly those calls in one process, on frames that a
real :class:`~acs_bridge.stepper.Stepper` steps and encodes (untimed: that is the server's
work), and times each phase. No Zenoh: the trainer never waits for a frame here, as behind an
infinitely fast server, so ``update_share`` is the share of the trainer's *busy* time spent in
``Learner.update`` and ``updates_per_s`` the most such a trainer does on one core.

The setup is ``acs-train``'s: the wargame with 3 UAVs, 16 worlds, default hyperparameters
(batch 1024, the paper's networks, 2048 warm-up transitions; a smaller replay capacity, see
:data:`BUFFER_SIZE`), one torch thread (``acs-trainer --threads 1``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import torch

from acs_bridge.messages import Command, frame_from_bytes, weights_to_bytes
from agents.evaluation.train_stats import TrainStats
from agents.learn.experience import ExperienceBuilder
from agents.learn.hparams import Hyperparameters
from agents.learn.registry import make_learner
from agents.pilots.learned import weights_config
from bench.measure import SEED, fixed_command, wargame_stepper

ALGOS = ("maddpg", "mardpg")
"""The learners measured: MADDPG and fast-MARDPG."""
WORLDS = 16
"""K: ``acs-train --worlds``' default."""
AGENTS = 3
"""UAVs per world: ``acs-train --agents``' default."""
THREADS = 1
"""Torch threads: ``acs-trainer --threads``' default."""
PUBLISH_EVERY = 10
"""Updates between weights messages: ``acs-trainer --publish-every``' default."""
BUFFER_SIZE = 65_536
"""Replay capacity. Smaller than the default (200,000) only so that start-up does not write
0.6 GB of zeros (fast-MARDPG's LSTM states); a window never fills either buffer and sampling
is uniform over what is stored, so an update costs the same."""
WARM_UPDATES = 2
"""Untimed updates before the window (torch's first calls allocate)."""
PHASES = ("decode", "ingest", "sample", "update", "publish")
"""The trainer's phases, in the order a tick runs them."""


@dataclass
class PhaseClock:
    """Seconds summed per phase of :data:`PHASES`."""

    seconds: dict[str, float] = field(default_factory=lambda: dict.fromkeys(PHASES, 0.0))

    def lap(self, phase: str, since: float) -> float:
        """Add the time from ``since`` to now to ``phase``; return now."""
        now = time.perf_counter()
        self.seconds[phase] += now - since
        return now

    @property
    def busy(self) -> float:
        """Seconds of every phase together: the trainer's busy time."""
        return sum(self.seconds.values())


class TrainerLoop:
    """A trainer's per-tick calls for one learner, timed into :attr:`clock`."""

    def __init__(self, algo: str, worlds: int = WORLDS, agents: int = AGENTS) -> None:
        self.stepper = wargame_stepper(worlds, agents)
        info = self.stepper.engine.info
        self.command = Command("bench", 0, info.agents, *fixed_command(worlds, agents))
        self.hparams = Hyperparameters(algo=algo, seed=SEED, buffer_size=BUFFER_SIZE)
        self.learner = make_learner(self.hparams, info.n_agents, info.obs_size)
        self.builder = ExperienceBuilder(self.learner, info)
        self.stats = TrainStats(info.n_worlds, info.n_targets)
        self.rng = np.random.default_rng(SEED)
        self.clock = PhaseClock()
        self.version = 0

    def tick(self) -> None:
        """The server's step (untimed), then the trainer's decode and ingest of its frame."""
        payload = self.stepper.step(replace(self.command, tick=self.stepper.tick)).to_bytes()
        t = time.perf_counter()
        frame = frame_from_bytes(payload)
        t = self.clock.lap("decode", t)
        self.builder.add(frame)
        self.stats.add(frame)
        self.clock.lap("ingest", t)

    def update(self) -> None:
        """Sample a batch, update, and encode the actors when a publication is due."""
        learner = self.learner
        t = time.perf_counter()
        batch = self.builder.replay.sample(learner.samples_per_update, self.rng)
        t = self.clock.lap("sample", t)
        learner.update(batch)
        t = self.clock.lap("update", t)
        if learner.updates % PUBLISH_EVERY == 0:
            self.version += 1
            weights_to_bytes("bench", self.version, learner.algo, learner.actor_arrays(),
                             self.hparams.noise_std, weights_config(learner))
            self.clock.lap("publish", t)

    def warm_up(self) -> None:
        """Fill the replay to ``warmup_steps`` (as the trainer does), update a few times,
        then start the clock afresh."""
        while self.builder.transitions < self.hparams.warmup_steps:
            self.tick()
        for _ in range(WARM_UPDATES):
            self.update()
        self.clock = PhaseClock()


def trainer_throughput(algo: str, seconds: float) -> dict[str, Any]:
    """Online training (one update per tick) of ``algo`` for ``seconds`` of trainer time."""
    loop = TrainerLoop(algo)
    threads = torch.get_num_threads()
    torch.set_num_threads(THREADS)
    try:
        loop.warm_up()
        updates = 0
        while updates == 0 or loop.clock.busy < seconds:
            loop.tick()
            loop.update()
            updates += 1
    finally:
        torch.set_num_threads(threads)
    busy, spent = loop.clock.busy, loop.clock.seconds
    return {"updates": updates, "busy_s": round(busy, 3),
            "updates_per_s": updates / busy,
            "update_share": spent["update"] / busy,
            "update_ms": 1e3 * spent["update"] / updates,
            "phases_ms_per_tick": {k: round(1e3 * v / updates, 3) for k, v in spent.items()}}


def setup() -> dict[str, Any]:
    """What every measurement of this module runs with, for the report."""
    hp = Hyperparameters()
    return {"scenario": "wargame", "worlds": WORLDS, "agents": AGENTS, "torch_threads": THREADS,
            "batch_size": hp.batch_size, "seq_len": hp.seq_len, "burn_in": hp.burn_in,
            "hidden": hp.hidden, "lstm_hidden": hp.lstm_hidden,
            "buffer_size": BUFFER_SIZE, "warmup_steps": hp.warmup_steps,
            "publish_every": PUBLISH_EVERY, "updates_per_tick": 1}
