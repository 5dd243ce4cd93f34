"""The trainer's per-simulation parts, for learning from one or several simulations at once.

Scale-out (docs/deploy.md): several servers, each its own ``<sim>``, and one trainer. Each
sim gets a client (all on one Zenoh session), an :class:`~agents.learn.experience.ExperienceBuilder`
writing into a replay buffer shared by all sims (each builder owns its sim's worlds, so
transitions of different (sim, world) pairs never mix), its own episode statistics and a
:class:`~apps.weights_link.WeightsPublisher` on its ``acs/<sim>/weights`` key.
"""

from __future__ import annotations

import contextlib
import os
import re
from dataclasses import dataclass

from acs_bridge.client import Client
from acs_bridge.zenoh_config import ZenohOptions
from agents.evaluation.train_stats import TrainStats
from agents.learn.checkpoint import CheckpointError, check_compatible, meta_from_info
from agents.learn.experience import ExperienceBuilder
from agents.learn.learner import Learner
from agents.pilots.teacher import RuleTeacher
from apps.weights_link import WeightsPublisher
from launch.cli import default_sim

SET_ENV = "ACS_TRAIN_SET"
"""Environment variable with ``--set`` overrides (``KEY=VALUE`` separated by , or spaces)."""


@dataclass
class SimFeed:
    """What the trainer keeps per simulation: its client, experience, stats and publisher."""

    client: Client
    """The simulation's client (frames in)."""
    builder: ExperienceBuilder
    """Rebuilds this sim's transitions into the shared replay buffer."""
    stats: TrainStats
    """Episodes and returns of this sim."""
    publisher: WeightsPublisher
    """Publishes weights on this sim's ``weights`` key."""


def make_feeds(clients: list[Client], learner: Learner, episodes: int = 0,
               action_repeat: int = 1) -> list[SimFeed]:
    """One :class:`SimFeed` per client, their builders sharing one replay buffer (one
    transition per decision of ``action_repeat`` ticks)."""
    infos = [c.info.engine for c in clients]
    for client, info in zip(clients[1:], infos[1:], strict=True):
        try:
            check_compatible(meta_from_info(infos[0]), info)
        except CheckpointError as exc:
            raise ValueError(f"acs/{client.sim} cannot share a trainer with "
                             f"acs/{clients[0].sim}: {exc}") from None
    replay = learner.make_replay(sum(i.n_worlds for i in infos))
    feeds, offset = [], 0
    hp = learner.hparams
    for client, info in zip(clients, infos, strict=True):
        teacher = (RuleTeacher(info, hp.teacher_shield_m, hp.teacher_homing_m)
                   if hp.teaches else None)
        feeds.append(SimFeed(client, ExperienceBuilder(learner, info, replay, offset,
                                                       action_repeat, teacher),
                             TrainStats(info.n_worlds, info.n_targets,
                                        episodes=episodes if not feeds else 0),
                             WeightsPublisher(client.session, client.sim)))
        offset += info.n_worlds
    return feeds


def env_sets() -> list[str]:
    """The ``KEY=VALUE`` items of ``ACS_TRAIN_SET`` (none when unset or empty)."""
    return [item for item in re.split(r"[,\s]+", os.environ.get(SET_ENV, "")) if item]


def sim_ids(values: list[str] | None) -> list[str]:
    """Simulation ids from ``--sim`` values (each may be a comma-separated list)."""
    ids = [s.strip() for v in values or [default_sim()] for s in v.split(",") if s.strip()]
    if len(set(ids)) != len(ids):
        raise ValueError(f"--sim names a simulation twice: {ids}")
    return ids


def open_clients(stack: contextlib.ExitStack, sims: list[str], connect: str | None,
                 zenoh_options: ZenohOptions | None = None,
                 timeout_s: float = 30.0) -> list[Client]:
    """One observer client per sim (the lossy ``monitor`` key with gaps refilled from the
    server's history, so a slow trainer never slows a server; acs_bridge.client), all on the
    first one's Zenoh session (closed last by ``stack``)."""
    first = stack.enter_context(Client(sim=sims[0], connect=connect, agent="trainer",
                                       timeout_s=timeout_s, commands=False, observer=True,
                                       zenoh_options=zenoh_options))
    return [first, *(stack.enter_context(Client(sim=sim, agent="trainer", timeout_s=timeout_s,
                                                session=first.session, commands=False,
                                                observer=True))
                     for sim in sims[1:])]
