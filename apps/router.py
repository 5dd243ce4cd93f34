"""``acs-router``: a standalone Zenoh router (there is no ``zenohd`` here) for scale-out.

    acs-router --listen tcp/0.0.0.0:7446                          # the hub
    acs-router --listen tcp/0.0.0.0:7446 --connect tcp/hub:7446   # a second host's router

A Python session in ``router`` mode, multicast scouting off, listening on ``--listen`` (env
``ACS_ZENOH_LISTEN``; default tcp/127.0.0.1:7447) and joining the routers of ``--connect``
(never from the environment: see :func:`acs_bridge.session.session_config`). Servers join it
with ``acs-server --connect``; agents, trainers and evaluators connect to it as clients.
Prints ``router: ready`` once listening and runs until SIGINT/SIGTERM.
"""

from __future__ import annotations

import argparse
import sys

from acs_bridge.lifecycle import stop_on_signals
from acs_bridge.session import (
    DEFAULT_ENDPOINT,
    LISTEN_ENV,
    configured_endpoints,
    open_router,
    session_config,
)
from acs_bridge.zenoh_config import add_zenoh_arguments, zenoh_options
from launch.cli import command_parser

READY_LINE = "router: ready"
"""Printed on stdout once the router listens."""


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface of ``acs-router``."""
    p = command_parser("acs-router", __doc__)
    p.add_argument("--listen", default=None,
                   help=f"endpoint(s) to listen on, comma-separated (env {LISTEN_ENV}; "
                   f"default {DEFAULT_ENDPOINT})")
    p.add_argument("--connect", default=None,
                   help="endpoint(s) of other routers to join, comma-separated")
    add_zenoh_arguments(p)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``acs-router``."""
    args = build_parser().parse_args(argv)
    stop = stop_on_signals()
    options = zenoh_options(args)
    try:
        config = session_config("router", args.listen, args.connect, zenoh_options=options)
        listen = ",".join(configured_endpoints(config, "listen/endpoints", "router"))
        session = open_router(listen=args.listen, connect=args.connect, zenoh_options=options)
    except Exception as exc:  # zenoh raises ZError for busy or malformed endpoints
        print(f"acs-router: error: cannot open Zenoh router: {exc}", file=sys.stderr)
        return 2
    print(f"{READY_LINE} on {listen} (zid {session.zid()})", file=sys.stderr, flush=True)
    print(READY_LINE, flush=True)
    try:
        stop.wait()
    finally:
        session.close()
    return 0


EXIT_CODES = {0: "stopped by SIGINT/SIGTERM",
              2: "the router could not listen (busy port, bad endpoint or config)"}
"""What each exit status of ``acs-router`` means."""


if __name__ == "__main__":
    sys.exit(main())
