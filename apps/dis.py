"""``acs-dis``: publish the battle as IEEE 1278.1 (DIS 7) Entity State PDUs over UDP.

    acs-dis                                     # world 0 of acs/default -> 127.0.0.1:3000
    acs-dis --address 192.168.1.255 --broadcast --port 3000 --exercise 7
    acs-dis --world 3 --site 42 --application 7 --connect tcp/sim-host:7447

Every tick, one Entity State PDU per UAV, radar and target of one world (``--world``,
default 0): ECEF position, velocity and orientation from the frame, a stable entity id,
force (UAVs red, radars and targets blue), a dead-reckoning algorithm and the entity's name
as marking (docs/dis.md). It follows the lossy ``monitor`` stream as an observer, like the
visualiser, so it never slows the simulation; frames it missed are refilled from the
server's history, and those that could not be are counted. Junk and frames of another run
are skipped (counted). SIGINT/SIGTERM stop it with exit 0 after a summary line; an address
that cannot be resolved or a send the OS refuses is an error with exit status 1.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from acs_bridge.client import Client, GatewayTimeoutError
from acs_bridge.errors import IncompatibleRunError
from acs_bridge.geodesy import LocalFrame
from acs_bridge.lifecycle import stop_on_signals
from acs_bridge.messages import Frame
from acs_bridge.session import RouterUnreachableError
from acs_bridge.zenoh_config import zenoh_options
from agents.dis.entities import entity_table
from agents.dis.kinematics import world_state
from agents.dis.udp import DEFAULT_ADDRESS, DEFAULT_PORT, DisSendError, UdpSender
from launch.cli import (
    add_connect_timeout,
    add_connection,
    add_idle_timeout,
    add_log_level,
    add_progress_every,
    add_sim,
    command_parser,
    int_within,
    non_negative_int,
    port,
    positive_int,
)
from launch.logs import setup_logging
from launch.output import say

if TYPE_CHECKING:  # imported when run: a missing opendis is then a clear error, not a trace
    from agents.dis.pdu import EntityStateBuilder

log = logging.getLogger("acs.dis")

READY_PREFIX = "acs-dis: following"
"""Start of the stderr line printed once it has joined (launchers and tests wait on it)."""
POLL_S = 0.2
"""Longest wait for a frame before the stop flag is looked at again."""


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface of ``acs-dis``."""
    p = command_parser("acs-dis", __doc__)
    add_sim(p, "the simulation to publish")
    add_connection(p)
    add_connect_timeout(p)
    p.add_argument("--world", type=non_negative_int, default=0,
                   help="which of the K batched worlds to send")
    p.add_argument("--address", default=DEFAULT_ADDRESS,
                   help="where the PDUs go: a host, an IP, a broadcast or multicast address")
    p.add_argument("--port", type=port, default=DEFAULT_PORT, help="UDP port")
    p.add_argument("--broadcast", action="store_true",
                   help="allow a broadcast --address (sets SO_BROADCAST)")
    p.add_argument("--ttl", type=int_within(0, 255), default=1,
                   help="multicast time-to-live (hops)")
    p.add_argument("--exercise", type=int_within(1, 255), default=1, help="DIS exercise id")
    p.add_argument("--site", type=int_within(0, 65535), default=1,
                   help="DIS site number of every entity id")
    p.add_argument("--application", type=int_within(0, 65535), default=1,
                   help="DIS application number of every entity id")
    p.add_argument("--max-ticks", type=positive_int, default=None,
                   help="exit after sending this many ticks")
    add_idle_timeout(p, 60.0, "no frame has come")
    add_progress_every(p, 10.0, "ticks sent")
    p.add_argument("--nice", type=int_within(0, 19), default=10,
                   help="lower this process's CPU priority by this much (0: leave it)")
    add_log_level(p)
    return p


@dataclass
class Stats:
    """What one ``acs-dis`` session sent."""

    ticks: int = 0
    """Frames turned into PDUs."""
    pdus: int = 0
    """PDUs sent."""
    skipped: int = 0
    """Frames skipped for non-finite values."""
    first_tick: int | None = None
    last_tick: int | None = None
    started: float = field(default_factory=time.monotonic)


class Publisher:
    """Frames of one world -> PDUs on the sender."""

    def __init__(self, client: Client, world: int, sender: UdpSender,
                 builder: EntityStateBuilder) -> None:
        self.world, self.sender, self.builder = world, sender, builder
        self.rotation = LocalFrame(*client.info.engine.origin).rotation
        self.stats = Stats()

    def publish(self, frame: Frame) -> None:
        """Send one PDU per entity of ``frame``'s world (raises DisSendError)."""
        s = frame.state
        position, velocity, angles = world_state(
            {"uav": s.uav, "radar": s.radar, "target": s.target}, self.world, self.rotation)
        if not (np.isfinite(position).all() and np.isfinite(velocity).all()):
            self.stats.skipped += 1
            log.warning("skipped tick %d: non-finite positions or velocities", frame.tick)
            return
        pdus = self.builder.build(frame.time_s, position, velocity, angles)
        self.sender.send(pdus)
        st = self.stats
        st.ticks, st.pdus, st.last_tick = st.ticks + 1, st.pdus + len(pdus), frame.tick
        st.first_tick = frame.tick if st.first_tick is None else st.first_tick


def summary(stats: Stats, client: Client, where: str) -> str:
    """The final line: PDUs, ticks, lost and rejected frames, rate."""
    span = max(1e-9, time.monotonic() - stats.started)
    ticks = f"ticks {stats.first_tick}..{stats.last_tick}" if stats.ticks else "no ticks"
    return (f"acs-dis: sent {stats.pdus} PDUs for {stats.ticks} ticks ({ticks}) to {where}, "
            f"{stats.pdus / span:.0f} PDUs/s since start; {client.lost_frames} frames lost (not "
            f"recoverable from the server's history), {client.rejected.total} messages "
            f"rejected, {stats.skipped} frames skipped (non-finite)")


def follow(publisher: Publisher, client: Client, stop: threading.Event,
           args: argparse.Namespace) -> None:
    """Publish every frame until stopped, ``--max-ticks`` or ``--idle-timeout``."""
    last_frame = last_progress = time.monotonic()
    while not stop.is_set():
        frame = client.next_frame(timeout_s=POLL_S)
        now = time.monotonic()
        if frame is not None:
            last_frame = now
            publisher.publish(frame)
            if args.max_ticks is not None and publisher.stats.ticks >= args.max_ticks:
                return
        elif args.idle_timeout > 0 and now - last_frame >= args.idle_timeout:
            log.info("no frame for %gs: stopping", args.idle_timeout)
            return
        if args.progress_every and now - last_progress >= args.progress_every:
            last_progress = now
            say(summary(publisher.stats, client, publisher.sender.where).replace(
                "acs-dis: sent", "acs-dis: progress: sent", 1), sys.stderr)


def run(args: argparse.Namespace, stop: threading.Event) -> int:
    """Connect, publish until stopped; return the exit status."""
    try:
        from agents.dis.pdu import EntityStateBuilder, check_ids
        check_ids(args.exercise, args.site, args.application)
        sender = UdpSender(args.address, args.port, args.broadcast, args.ttl)
    except (ImportError, ValueError, DisSendError) as exc:
        say(f"acs-dis: error: {exc}", sys.stderr)
        return 1 if isinstance(exc, DisSendError) else 2
    try:
        client = Client(sim=args.sim, connect=args.connect, agent="dis",
                        timeout_s=args.connect_timeout, commands=False,
                        zenoh_options=zenoh_options(args), observer=True, join="latest")
    except (GatewayTimeoutError, RouterUnreachableError, ValueError) as exc:
        sender.close()
        say(f"acs-dis: error: {exc}", sys.stderr)
        return 2
    with client, sender:
        info = client.info.engine
        if not 0 <= args.world < info.n_worlds:
            say(f"acs-dis: error: --world {args.world} does not exist; acs/{args.sim} has "
                f"worlds 0..{info.n_worlds - 1}", sys.stderr)
            return 2
        table = entity_table(info)
        builder = EntityStateBuilder(table, args.exercise, args.site, args.application)
        publisher = Publisher(client, args.world, sender, builder)
        say(f"{READY_PREFIX} acs/{args.sim}/monitor, world {args.world}: {len(table)} entities "
            f"a tick ({info.n_agents} UAVs, {info.n_radars} radars, {info.n_targets} targets) "
            f"to {sender.where}, exercise {args.exercise}, site {args.site}, application "
            f"{args.application}", sys.stderr)
        failed = None
        try:
            follow(publisher, client, stop, args)
        except (DisSendError, IncompatibleRunError) as exc:
            failed = str(exc)
        say(summary(publisher.stats, client, sender.where), sys.stderr)
    if failed is not None:
        say(f"acs-dis: error: {failed}", sys.stderr)
        return 1
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``acs-dis``."""
    args = build_parser().parse_args(argv)
    setup_logging(args)
    if args.nice > 0:
        os.nice(args.nice)  # before any thread starts, so Zenoh's inherit it
    stop = stop_on_signals()
    return run(args, stop)


EXIT_CODES = {0: "published until --max-ticks, a signal or an idle server",
              1: "sending failed (the UDP socket refused a PDU) or the run changed",
              2: "could not start: bad flags, no server, no such --world, an unusable address"}
"""What each exit status of ``acs-dis`` means."""


if __name__ == "__main__":
    sys.exit(main())
