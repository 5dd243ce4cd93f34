"""Opening Zenoh sessions the way the gateway expects: explicit endpoints, no multicast.

The server opens its session in ``router`` mode listening on an endpoint; clients open in
``client`` mode connected to it. ``ACS_ZENOH_LISTEN`` and ``ACS_ZENOH_CONNECT`` (comma-
separated endpoints) override the defaults; flags override the environment.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import time

import zenoh

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
"""Where the server listens and clients connect when nothing else is said."""

LISTEN_ENV = "ACS_ZENOH_LISTEN"
"""Environment variable with the endpoints a server (router) listens on."""
CONNECT_ENV = "ACS_ZENOH_CONNECT"
"""Environment variable with the endpoints a client connects to."""


def _endpoints(value: str | list[str] | None, env: str) -> list[str]:
    """Endpoints from an explicit value, else the environment, else the default."""
    if value is None:
        value = os.environ.get(env) or DEFAULT_ENDPOINT
    if isinstance(value, str):
        value = [v.strip() for v in value.split(",") if v.strip()]
    for endpoint in value:
        if "/" not in endpoint:
            raise ValueError(f"Zenoh endpoint {endpoint!r} must look like tcp/HOST:PORT")
    return list(value)


def session_config(mode: str, listen: str | list[str] | None = None,
                   connect: str | list[str] | None = None,
                   multicast: bool = False) -> zenoh.Config:
    """A Zenoh config for ``mode`` (``router``, ``peer`` or ``client``)."""
    if mode not in ("router", "peer", "client"):
        raise ValueError(f"Zenoh mode must be router, peer or client, not {mode!r}")
    config = zenoh.Config()
    config.insert_json5("mode", json.dumps(mode))
    config.insert_json5("scouting/multicast/enabled", json.dumps(multicast))
    if mode == "router" or listen is not None:
        config.insert_json5("listen/endpoints", json.dumps(_endpoints(listen, LISTEN_ENV)))
    # a router joins other routers only when told so explicitly, never from the environment
    # (a shared compose environment would otherwise make a server connect to itself)
    if connect is not None or (mode != "router" and (mode == "client" or
                                                      os.environ.get(CONNECT_ENV))):
        config.insert_json5("connect/endpoints", json.dumps(_endpoints(connect, CONNECT_ENV)))
    return config


def open_router(listen: str | list[str] | None = None,
                connect: str | list[str] | None = None) -> zenoh.Session:
    """Open a router-mode session (what a server, or a standalone router, uses)."""
    return zenoh.open(session_config("router", listen=listen, connect=connect))


class RouterUnreachableError(ConnectionError):
    """No Zenoh router answered at the given endpoints before the deadline."""


def open_client(connect: str | list[str] | None = None, timeout_s: float = 10.0) -> zenoh.Session:
    """Open a client-mode session, retrying until a router answers or ``timeout_s`` passes.

    Retrying lets an agent start before (or together with) its server.
    """
    config_endpoints = _endpoints(connect, CONNECT_ENV)
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return zenoh.open(session_config("client", connect=config_endpoints))
        except zenoh.ZError as exc:
            if time.monotonic() >= deadline:
                raise RouterUnreachableError(
                    f"no Zenoh router at {config_endpoints} within {timeout_s:g}s ({exc})"
                ) from None
            time.sleep(0.2)  # a router that is still starting; try again


def free_loopback_endpoint() -> str:
    """A ``tcp/127.0.0.1:PORT`` endpoint whose port was free a moment ago."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def add_server_endpoint_argument(parser: argparse.ArgumentParser, flag: str = "--connect"
                                 ) -> None:
    """Add the flag a client process uses to name its server's Zenoh endpoint(s)."""
    parser.add_argument(flag, default=None,
                        help=f"Zenoh endpoint(s) of the server, comma-separated (env "
                        f"{CONNECT_ENV}; default {DEFAULT_ENDPOINT})")
