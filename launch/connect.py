"""A command's first step, defined once: connect to the server, or say why not and exit.

    client = connect("acs-agent", sim=args.sim, connect=args.connect, ...)

No server (or no router) within ``--connect-timeout`` and bad client arguments print
``PROG: error: ...`` and exit with status 2; Ctrl-C while connecting prints
``PROG: interrupted while connecting`` and exits with status 130, with no traceback.
Whatever the half-made client had declared is closed with it (:class:`~acs_bridge.client.Client`),
so the exit is immediate.
"""

from __future__ import annotations

import sys
from typing import Any

from acs_bridge.client import Client, GatewayTimeoutError
from acs_bridge.session import RouterUnreachableError

INTERRUPTED_STATUS = 130
"""Exit status after Ctrl-C while connecting (128 + SIGINT, as a shell reports it)."""


def connect(prog: str, **client_args: Any) -> Client:
    """A :class:`Client` made with ``client_args``; on failure a message and ``SystemExit``."""
    try:
        return Client(**client_args)
    except (GatewayTimeoutError, RouterUnreachableError, ValueError) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    except KeyboardInterrupt:
        print(f"{prog}: interrupted while connecting", file=sys.stderr)
        raise SystemExit(INTERRUPTED_STATUS) from None
