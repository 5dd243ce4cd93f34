"""``acs-agent``: fly the UAVs of a running server, answering every frame with a command.

    acs-agent --sim default --connect tcp/127.0.0.1:7447            # greedy scripted policy

The agent joins at the server's latest frame, then answers each new frame of every world
with one command for all UAVs. It exits after ``--episodes`` finished episodes (counted over
all worlds), after ``--max-ticks`` answered ticks, on SIGINT/SIGTERM, or when the server has
been silent for ``--idle-timeout`` seconds.
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading

from acs_bridge.client import Client, GatewayError, GatewayTimeoutError
from acs_bridge.session import CONNECT_ENV, DEFAULT_ENDPOINT, RouterUnreachableError
from agents.scripted import GreedyPolicy

log = logging.getLogger("acs.agent")

POLICIES = {"greedy": GreedyPolicy}
"""Scripted policies by name."""


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface of ``acs-agent``."""
    p = argparse.ArgumentParser(prog="acs-agent", description=__doc__.splitlines()[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--sim", default="default", help="simulation id to fly")
    p.add_argument("--connect", default=None,
                   help=f"Zenoh endpoint(s) of the server (env {CONNECT_ENV}; "
                   f"default {DEFAULT_ENDPOINT})")
    p.add_argument("--agent", default="agent", help="this agent's name (in errors and keys)")
    p.add_argument("--policy", choices=sorted(POLICIES), default="greedy")
    p.add_argument("--episodes", type=int, default=None, help="exit after this many episodes")
    p.add_argument("--max-ticks", type=int, default=None, help="exit after this many ticks")
    p.add_argument("--idle-timeout", type=float, default=30.0,
                   help="exit when no frame arrives for this many seconds")
    p.add_argument("--log-level", default="INFO", choices=("DEBUG", "INFO", "WARNING"))
    return p


def fly(client: Client, policy: GreedyPolicy, stop: threading.Event,
        episodes: int | None = None, max_ticks: int | None = None,
        idle_timeout_s: float = 30.0) -> tuple[int, int]:
    """Answer frames until a limit is reached; return (ticks answered, episodes finished)."""
    frame = client.fetch_latest()
    answered, finished, last_tick = 0, 0, None
    while not stop.is_set():
        if frame is not None and frame.tick != last_tick:
            velocity, direction = policy.act(frame.state.obs)
            client.send(velocity, direction, tick=frame.tick)
            last_tick = frame.tick
            answered += 1
            finished += sum(1 for e in frame.state.events if e["kind"] == "episode_end")
            if (episodes is not None and finished >= episodes) or (
                    max_ticks is not None and answered >= max_ticks):
                break
        frame = client.next_frame(timeout_s=idle_timeout_s)
        if frame is None:
            log.info("no frame for %.0fs; the server is gone or idle", idle_timeout_s)
            break
    return answered, finished


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``acs-agent``."""
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=args.log_level, format="%(asctime)s %(name)s %(message)s")
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        client = Client(sim=args.sim, connect=args.connect, agent=args.agent)
    except (GatewayTimeoutError, RouterUnreachableError, ValueError) as exc:
        print(f"acs-agent: error: {exc}", file=sys.stderr)
        return 2
    with client:
        policy = POLICIES[args.policy](client.info.engine)
        log.info("flying %s of acs/%s with the %s policy", list(client.info.engine.agents),
                 args.sim, args.policy)
        try:
            ticks, episodes = fly(client, policy, stop, args.episodes, args.max_ticks,
                                  args.idle_timeout)
        except GatewayError as exc:
            print(f"acs-agent: error: the server refused a command: {exc}", file=sys.stderr)
            return 1
    log.info("answered %d ticks, saw %d episodes end", ticks, episodes)
    return 0


if __name__ == "__main__":
    sys.exit(main())
