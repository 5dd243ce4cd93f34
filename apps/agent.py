"""``acs-agent``: fly the UAVs of a running server, answering every frame with a command.

    acs-agent --sim default --connect tcp/127.0.0.1:7447            # greedy scripted policy
    acs-agent --policy planner --sim default                        # radar-aware planner
    acs-agent runs/wargame/policy.pt --connect tcp/127.0.0.1:7447   # a trained policy
    acs-agent runs/peers/mappo/actor.ts --sim default               # another library's actor
    acs-agent --train --sim train                                   # the actor of acs-train

With a CHECKPOINT the agent flies its actors (checked against the server's ``info``),
deterministically unless ``--noise STD`` adds Gaussian exploration (seeded by ``--seed``).
A CHECKPOINT ending in ``.ts`` is an actor another library trained on our PettingZoo env
(``study.peers``), exported as TorchScript: it flies deterministically, as the env would
apply its actions (``agents.pilots.external``), with no option of ours.
``--train`` needs no checkpoint: it waits for the trainer's first ``weights`` message and acts
with the exploration std each message carries (and its ``pace_ticks``, docs/training.md).
A learned agent always listens on ``acs/<sim>/weights`` and swaps in newer actor weights
between ticks, without stopping; it logs ``weights version V in use`` each time.

A learned policy flies with flight options (``agents.learn.flight``): by default those it
was trained with (``--flight trained``), or the actor alone (``--flight actor``), with single
options set by ``--shield``, ``--homing`` and ``--action-repeat``. With ``action_repeat`` M
each command is held for M episode steps; with a shield margin its headings are shielded
from the radars (``agents.pilots.shield``); with ``homing`` M each UAV within M metres of
its nearest unfound target flies straight at it (``agents.pilots.homing``). It logs what
flies at start. With the hyperparameter ``demo_worlds`` D, ``--train`` flies worlds
0..D-1 with the radar-aware planner (docs/training.md, Options for avoiding the radars).

The agent joins at the server's latest frame, then answers each new frame of every world
with one command for all UAVs. When the server restarts (a new run), it answers the new
run's current frame, its policy state reset. It warns (at most once a second) when another
agent tries to command its UAVs, or owns the UAVs it commands (``owner_conflict``). One
process flies as one ``--agent`` name: a second one started with the same name exits 2 at
once, saying so, before it sends a command (:mod:`acs_bridge.agent_claim`). It exits after
``--episodes`` finished episodes (counted over all worlds), after ``--max-ticks`` answered
ticks, on SIGINT/SIGTERM, or when the server has been silent for ``--idle-timeout`` seconds.

Exit status: 0 when it flew; 2 when it could not start (no server, an unusable checkpoint or
policy, its ``--agent`` name taken, or a server that reserves every UAV for other agents,
``acs-server --assign``); 1 when flying failed: ``--max-refusals`` commands in a
row refused by the server (or every command refused), or the policy produced NaN or
infinite actions (:mod:`apps.command_watch`), each with the reason on stderr.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from acs_bridge.agent_claim import DuplicateAgentError, claim_agent
from acs_bridge.assignment import check_commands_some
from acs_bridge.client import Client, GatewayError, IncompatibleRunError
from acs_bridge.engine import EngineInfo
from acs_bridge.events import EventKind
from acs_bridge.lifecycle import stop_on_signals
from acs_bridge.messages import Frame
from acs_bridge.zenoh_config import zenoh_options
from agents.learn.checkpoint import CheckpointError
from agents.pilots.decisions import FramePolicy
from agents.pilots.external import ExternalPolicy, is_external_actor
from agents.pilots.learned import LearnedPolicy
from agents.pilots.options import with_options
from agents.pilots.planner import RadarAwarePlanner
from agents.pilots.scripted import GreedyPolicy
from agents.pilots.shipped import shipped_policy
from apps.command_watch import (
    MAX_REFUSALS,
    CommandsRefusedError,
    CommandWatch,
    NonFiniteActionError,
    check_finite,
)
from apps.flight_flags import add_flight_arguments, resolve_flight
from apps.weights_link import WeightsFeed
from launch.cli import (
    add_connect_timeout,
    add_connection,
    add_idle_timeout,
    add_log_level,
    add_sim,
    command_parser,
    idle_limit,
    non_negative_float,
    non_negative_int,
    positive_float,
    positive_int,
)
from launch.connect import connect
from launch.logs import setup_logging

log = logging.getLogger("acs.agent")

OWNER_WARN_EVERY_S = 1.0
"""Shortest interval between two owner-conflict warnings."""


class ScriptedPolicy:
    """A scripted policy (``act(obs)``) behind the frame interface of :class:`LearnedPolicy`."""

    def __init__(self, policy: GreedyPolicy) -> None:
        self.policy = policy

    def act_frame(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        """Speeds and directions answering ``frame``."""
        return self.policy.act(frame.state.obs)


SPEED_RANGE_REFUSAL = "speed range differs"
"""What a checkpoint's refusal of the engine's speed range says (``check_compatible``)."""

POLICIES: dict[str, Callable[[EngineInfo], FramePolicy]] = {
    "greedy": lambda info: ScriptedPolicy(GreedyPolicy(info)),
    "planner": RadarAwarePlanner,
}
"""Scripted policies by name (``--policy``): the greedy floor and the radar-aware ceiling."""


@dataclass
class StopConditions:
    """When :func:`fly` stops."""

    episodes: int | None = None
    """Finished episodes (over all worlds)."""
    max_ticks: int | None = None
    """Answered ticks."""
    idle_timeout_s: float | None = 60.0
    """Seconds without a frame (None: never)."""
    max_refusals: int = MAX_REFUSALS
    """Refused commands in a row after which flying fails (:class:`CommandWatch`)."""


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface of ``acs-agent``."""
    p = command_parser("acs-agent", __doc__)
    p.add_argument("checkpoint", nargs="?", type=Path, default=None,
                   help="checkpoint whose actors fly, or an exported actor (.ts) "
                   "(default: the scripted --policy)")
    add_sim(p, "the simulation to fly")
    add_connection(p)
    add_connect_timeout(p)
    p.add_argument("--agent", default="agent", help="this agent's name (in errors and keys)")
    p.add_argument("--policy", choices=sorted(POLICIES), default="greedy",
                   help="scripted policy flown without a CHECKPOINT")
    p.add_argument("--shipped", action="store_true",
                   help="fly the trained policy shipped for the server's scenario and agent "
                   "count (policies/best.json) instead of a CHECKPOINT")
    p.add_argument("--train", action="store_true",
                   help="act for a trainer: its weights and its exploration noise")
    p.add_argument("--clamp-speed", action="store_true",
                   help="fly a checkpoint trained for another speed range: its speeds as it "
                   "learned them, clipped into the engine's range (e.g. on --engine jsbsim)")
    p.add_argument("--noise", type=non_negative_float, default=0.0,
                   help="Gaussian exploration std (learned policies, not with --train)")
    p.add_argument("--seed", type=non_negative_int, default=0,
                   help="seed of the exploration noise")
    p.add_argument("--weights-timeout", type=positive_float, default=60.0, metavar="SECONDS",
                   help="--train: seconds to wait for the trainer's first weights")
    p.add_argument("--episodes", type=positive_int, default=None,
                   help="exit after this many episodes")
    p.add_argument("--max-ticks", type=positive_int, default=None,
                   help="exit after this many ticks")
    add_idle_timeout(p, 60.0, "no frame has come")
    p.add_argument("--max-refusals", type=positive_int, default=MAX_REFUSALS,
                   help="exit 1 after this many commands in a row refused by the server")
    add_flight_arguments(p)
    add_log_level(p)
    return p


class WeightsFollower:
    """Swaps newer published weights into a learned policy between ticks.

    In ``train`` mode it also takes each message's exploration std and its ``pace_ticks``:
    after that many ticks on one weights version (0: never) it waits up to ``wait_s`` for the
    next one, so the trainer's update-to-tick ratio holds even when updates are slower than
    the simulation.
    """

    def __init__(self, policy: LearnedPolicy, feed: WeightsFeed, stop: threading.Event,
                 train: bool = False, pace_ticks: int = 0, wait_s: float = 5.0) -> None:
        self.policy, self.feed, self.stop, self.train = policy, feed, stop, train
        self.pace_ticks, self.wait_s = pace_ticks if train else 0, wait_s
        self.since = 0
        """Ticks answered with the weights in use."""

    def before_tick(self) -> None:
        """Take the newest weights, waiting for them first if pacing says so."""
        weights = self.feed.newest()
        if weights is None and self.pace_ticks > 0 and self.since >= self.pace_ticks:
            deadline = time.monotonic() + self.wait_s
            while weights is None and not self.stop.is_set() and time.monotonic() < deadline:
                weights = self.feed.newest(timeout_s=0.25)
        if weights is None or weights.version <= self.policy.version:
            return
        try:
            self.policy.load_weights(weights)
        except ValueError as e:
            log.warning("ignoring weights version %d: %s", weights.version, e)
            return
        if self.train:
            self.policy.noise_std, self.pace_ticks = weights.noise_std, weights.pace_ticks
        self.since = 0
        log.info("weights version %d in use (noise %.3f)", weights.version,
                 self.policy.noise_std)

    def after_tick(self) -> None:
        """Count one answered tick."""
        self.since += 1


class OwnershipLog:
    """Warns, at most once per :data:`OWNER_WARN_EVERY_S`, about ``owner_conflict`` events
    that concern this agent: another agent commanding its UAVs, or its own commands refused
    because another agent owns the UAVs (docs/protocol.md, section 6.5)."""

    def __init__(self, agent: str) -> None:
        self.agent = agent
        self.conflicts = 0
        """Owner conflicts seen that concern this agent."""
        self._last = -OWNER_WARN_EVERY_S

    def frame(self, frame: Frame) -> None:
        """Look at one frame's events."""
        for event in frame.state.events:
            if event["kind"] != EventKind.OWNER_CONFLICT or self.agent not in (
                    event["agent"], event["owner"]):
                continue
            self.conflicts += 1
            now = time.monotonic()
            if now - self._last < OWNER_WARN_EVERY_S:
                continue
            self._last = now
            if event["owner"] == self.agent:
                log.warning("agent %r tried to command our UAVs %s; the server refused it "
                            "(%d conflicts so far)", event["agent"], event["uavs"],
                            self.conflicts)
            else:
                log.warning("the server refused our commands for %s: agent %r owns them "
                            "(%d conflicts so far)", event["uavs"], event["owner"],
                            self.conflicts)


def _forget(policy: FramePolicy) -> None:
    """Drop what a policy keeps between frames (LSTM states, plans): a new run began."""
    forget = getattr(policy, "forget", None)
    if forget is not None:
        forget()


def fly(client: Client, policy: FramePolicy, stop: threading.Event,
        limits: StopConditions, follower: WeightsFollower | None = None) -> tuple[int, int]:
    """Answer frames until a limit is reached; return (ticks answered, episodes finished).

    A frame of a new run (the server restarted) resets the policy's state before it is
    answered; the client hands over the new run's current frame first (acs_bridge.client).
    """
    frame = client.fetch_latest()
    watch = CommandWatch(client, limits.max_refusals)
    owners = OwnershipLog(client.agent)
    answered, finished, last, run = 0, 0, None, client.run
    while not stop.is_set():
        if frame is not None and (frame.run, frame.seq) != last:
            if frame.run != run:
                log.warning("new run %s of acs/%s (was %s): answering its tick %d",
                            frame.run, client.sim, run, frame.tick)
                run = frame.run
                _forget(policy)
            owners.frame(frame)
            watch.new_frame()
            if follower is not None:
                follower.before_tick()
            velocity, direction = policy.act_frame(frame)
            check_finite(velocity, direction, frame.tick, client.info.engine.agents)
            client.send(velocity, direction, tick=frame.tick)
            watch.sent(frame.tick, velocity, direction)
            last = (frame.run, frame.seq)
            answered += 1
            if follower is not None:
                follower.after_tick()
            finished += sum(1 for e in frame.state.events
                            if e["kind"] == EventKind.EPISODE_END)
            if (limits.episodes is not None and finished >= limits.episodes) or (
                    limits.max_ticks is not None and answered >= limits.max_ticks):
                break
        frame = _next_frame(client, stop, limits.idle_timeout_s, watch)
        if frame is None and not stop.is_set():
            log.info("no frame for %.0fs; the server is gone or idle", limits.idle_timeout_s)
            break
    watch.finish()
    return answered, finished


def _next_frame(client: Client, stop: threading.Event, timeout_s: float | None,
                watch: CommandWatch) -> Frame | None:
    """The next frame, waiting in short slices so that a stop request is seen quickly and
    refusals of the last command are handled (:class:`CommandWatch`) while waiting; None
    after ``timeout_s`` (never with None)."""
    deadline = math.inf if timeout_s is None else time.monotonic() + timeout_s
    while not stop.is_set():
        watch.poll()
        frame = client.next_frame(timeout_s=max(0.0, min(0.05, deadline - time.monotonic())))
        if frame is not None or time.monotonic() >= deadline:
            return frame
    return None


def make_policy(args: argparse.Namespace, client: Client,
                feed: WeightsFeed) -> FramePolicy:
    """The policy the flags ask for; raises ``CheckpointError``/``ValueError`` if unusable."""
    info = client.info.engine
    rng = np.random.default_rng(args.seed)
    if args.shipped:
        args.checkpoint = shipped_policy(info.scenario, info.n_agents)
        if args.checkpoint is None:
            raise ValueError(f"no trained policy is shipped for {info.scenario} with "
                             f"{info.n_agents} UAVs (policies/best.json); give a CHECKPOINT")
    if args.checkpoint is not None and is_external_actor(args.checkpoint):
        if args.noise or args.clamp_speed:
            raise ValueError("--noise and --clamp-speed are for our checkpoints, not for an "
                             f"exported actor ({args.checkpoint})")
        external = ExternalPolicy.from_file(args.checkpoint, info)
        log.info("flying %s with %s (%s)", list(info.agents), args.checkpoint, external.algo)
        return external
    if args.checkpoint is not None:
        try:
            policy = LearnedPolicy.from_checkpoint(args.checkpoint, info,
                                                   clamp_speed=args.clamp_speed,
                                                   noise_std=args.noise, rng=rng)
        except CheckpointError as exc:
            if SPEED_RANGE_REFUSAL not in str(exc):
                raise
            raise CheckpointError(f"{exc}; --clamp-speed (acs-agent, acs-eval) flies it "
                                  "anyway, its speeds clipped into the engine's range") from None
        log.info("flying %s with %s (%s)", list(info.agents), args.checkpoint,
                 policy.learner.algo)
        return policy
    if not args.train:
        log.info("flying %s with the %s policy", list(info.agents), args.policy)
        return POLICIES[args.policy](info)
    weights = feed.fetch(args.weights_timeout)
    if weights is None:
        raise ValueError(f"no weights from a trainer on {feed.key} within "
                         f"{args.weights_timeout:g}s")
    policy = LearnedPolicy.from_weights(weights, info, noise_std=weights.noise_std, rng=rng)
    log.info("weights version %d in use (noise %.3f)", weights.version, policy.noise_std)
    return policy


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``acs-agent``."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.shipped and (args.checkpoint is not None or args.train):
        parser.error("--shipped flies the shipped policy: give no CHECKPOINT and no --train")
    setup_logging(args)
    torch.set_num_threads(1)
    client = connect("acs-agent", sim=args.sim, connect=args.connect, agent=args.agent,
                     timeout_s=args.connect_timeout, zenoh_options=zenoh_options(args))
    stop = stop_on_signals()
    with client:
        feed = WeightsFeed(client.session, args.sim)
        claim = None
        try:
            claim = claim_agent(client.session, client.sim, client.agent)
            mine = check_commands_some(client.info.assignment, client.agent,
                                       client.info.engine.agents)
            if len(mine) < len(client.info.engine.agents):
                log.info("agent %r commands %s (the server reserves the others)",
                         client.agent, list(mine))
            policy = make_policy(args, client, feed)
            limits = StopConditions(args.episodes, args.max_ticks,
                                    idle_limit(args.idle_timeout), args.max_refusals)
            follower = None
            if isinstance(policy, LearnedPolicy):
                follower = WeightsFollower(policy, feed, stop, args.train)
                flight = resolve_flight(args, policy.flight)
                log.info("flying %s", flight.describe())
                policy = with_options(policy, client.info.engine, args.train, flight)
            ticks, episodes = fly(client, policy, stop, limits, follower)
        except (CheckpointError, ValueError, DuplicateAgentError) as exc:
            print(f"acs-agent: error: {exc}", file=sys.stderr)
            return 2
        except GatewayError as exc:
            print(f"acs-agent: error: the server refused a command: {exc}", file=sys.stderr)
            return 1
        except (CommandsRefusedError, NonFiniteActionError, IncompatibleRunError) as exc:
            print(f"acs-agent: error: {exc}", file=sys.stderr)
            return 1
        finally:
            feed.close()
            if claim is not None:
                claim.close()
    log.info("answered %d ticks, saw %d episodes end", ticks, episodes)
    return 0


EXIT_CODES = {0: "flew until a limit, a signal or an idle server",
              1: "flying failed: --max-refusals commands in a row refused, or a NaN or "
                 "infinite action",
              2: "could not start: bad flags, no server, an unusable checkpoint or policy, "
                 "another process already flies as this --agent, or the server reserves every "
                 "UAV for other agents",
              130: "interrupted (Ctrl-C) while connecting"}
"""What each exit status of ``acs-agent`` means."""


if __name__ == "__main__":
    sys.exit(main())
