"""Opening Zenoh sessions the way the gateway expects: explicit endpoints, no multicast.

The server opens its session in ``router`` mode listening on an endpoint; clients open in
``client`` mode connected to it. ``ACS_ZENOH_LISTEN`` and ``ACS_ZENOH_CONNECT`` (comma-
separated endpoints) override the defaults; flags override the environment. A Zenoh config
file and ``KEY:VALUE`` overrides (:mod:`acs_bridge.zenoh_config`) can add anything else,
TLS, user/password authentication and access control among them (docs/security.md).
Every session opened here is closed at exit if nobody closed it (:mod:`acs_bridge.exit_close`).
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import json
import os
import socket
import time

import zenoh

from acs_bridge.exit_close import close_at_exit
from acs_bridge.zenoh_config import (
    ZenohOptions,
    add_zenoh_arguments,
    clean_error,
    insert,
    is_default,
)

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
"""Where the server listens and clients connect when nothing else is said."""

LISTEN_ENV = "ACS_ZENOH_LISTEN"
"""Environment variable with the endpoints a server (router) listens on."""
CONNECT_ENV = "ACS_ZENOH_CONNECT"
"""Environment variable with the endpoints a client connects to."""

CLIENT_RETRY = {"period_init_ms": 100, "period_max_ms": 500, "period_increase_factor": 1.5}
"""How a client session retries a lost router (Zenoh's ``connect/retry``, unless the user's
config sets it): Zenoh's default backs off from 1 s to 4 s, so a client could take up to 4 s
to see a restarted server; with these it is back within half a second of the server being
up (docs/reliability.md)."""

REFUSALS_BEFORE_GIVING_UP = 3
"""With a Zenoh config in use, a client gives up after this many refusals in a row by a
router that is reachable (wrong credentials do not get better by waiting)."""


def _endpoints(value: str | list[str] | None, env: str | None) -> list[str] | None:
    """Endpoints from an explicit value, else the environment ``env``; None if neither."""
    if value is None and env is not None:
        value = os.environ.get(env) or None
    if value is None:
        return None
    if isinstance(value, str):
        value = [v.strip() for v in value.split(",") if v.strip()]
    for endpoint in value:
        if "/" not in endpoint:
            raise ValueError(f"Zenoh endpoint {endpoint!r} must look like tcp/HOST:PORT")
    return list(value)


def _set_endpoints(config: zenoh.Config, key: str, endpoints: list[str] | None) -> None:
    """Set ``key`` to ``endpoints``, or to the default where neither they nor the file say."""
    if endpoints is None and is_default(config, key):
        endpoints = [DEFAULT_ENDPOINT]
    if endpoints is not None:
        insert(config, key, endpoints)


def session_config(mode: str, listen: str | list[str] | None = None,
                   connect: str | list[str] | None = None, multicast: bool = False,
                   zenoh_options: ZenohOptions | None = None) -> zenoh.Config:
    """The Zenoh config of a ``mode`` (``router``, ``peer`` or ``client``) session.

    The user's file first, then the gateway's settings, then the user's overrides
    (precedence in :mod:`acs_bridge.zenoh_config`).
    """
    if mode not in ("router", "peer", "client"):
        raise ValueError(f"Zenoh mode must be router, peer or client, not {mode!r}")
    options = zenoh_options or ZenohOptions()
    config = options.load()
    insert(config, "mode", mode)
    insert(config, "scouting/multicast/enabled", multicast)
    if mode == "router" or listen is not None:
        _set_endpoints(config, "listen/endpoints", _endpoints(listen, LISTEN_ENV))
    # a router joins other routers only when told so explicitly, never from the environment
    # (a shared compose environment would otherwise make a server connect to itself)
    if connect is not None:
        insert(config, "connect/endpoints", _endpoints(connect, None))
    elif mode == "client" or (mode == "peer" and os.environ.get(CONNECT_ENV)):
        _set_endpoints(config, "connect/endpoints", _endpoints(None, CONNECT_ENV))
    options.apply_overrides(config)
    return config


def configured_endpoints(config: zenoh.Config, key: str, mode: str) -> list[str]:
    """The endpoints ``config`` gives ``mode`` under ``key`` (``listen/endpoints`` or
    ``connect/endpoints``; Zenoh also accepts a per-mode mapping there)."""
    value = json.loads(config.get_json(key))
    return list(value.get(mode) or []) if isinstance(value, dict) else list(value or [])


class RouterStartError(ConnectionError):
    """A router-mode session could not be opened (busy port, bad TLS files, ...)."""


def _busy(endpoints: list[str]) -> int | None:
    """The port of the first ``tcp``/``tls`` endpoint that cannot be bound (in use), if any."""
    for endpoint in endpoints:
        protocol, _, address = endpoint.partition("/")
        host, _, port = address.split("#")[0].rpartition(":")
        if protocol not in ("tcp", "tls") or not port.isdigit():
            continue
        try:
            with socket.socket(socket.AF_INET6 if ":" in host.strip("[]") else socket.AF_INET
                               ) as probe:
                probe.bind((host.strip("[]"), int(port)))
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                return int(port)
    return None


def port_hint(port: int) -> str:
    """How to pick another port than ``port``, which is in use."""
    return (f"port {port} is in use by another process (another server?): listen on another "
            f"with --listen tcp/127.0.0.1:PORT or {LISTEN_ENV}=tcp/127.0.0.1:PORT, and "
            f"connect clients with --connect or {CONNECT_ENV} (acs-up moves compose.yaml's "
            f"servers with --port 7447=PORT)")


def open_router(listen: str | list[str] | None = None,
                connect: str | list[str] | None = None,
                zenoh_options: ZenohOptions | None = None) -> zenoh.Session:
    """Open a router-mode session (what a server, or a standalone router, uses); a busy
    port's error says how to pick another."""
    config = session_config("router", listen=listen, connect=connect,
                            zenoh_options=zenoh_options)
    try:
        return close_at_exit(zenoh.open(config))
    except zenoh.ZError as exc:
        port = _busy(configured_endpoints(config, "listen/endpoints", "router"))
        hint = "" if port is None else f"; {port_hint(port)}"
        raise RouterStartError(clean_error(exc) + hint) from None


class RouterUnreachableError(ConnectionError):
    """No Zenoh router answered at the given endpoints before the deadline."""


class SessionRefusedError(RouterUnreachableError):
    """A router listens at the endpoint but refused the session (TLS or credentials)."""


def _reachable(endpoints: list[str]) -> str | None:
    """The first ``tcp``/``tls``/``ws`` endpoint that accepts a TCP connection, if any."""
    for endpoint in endpoints:
        protocol, _, address = endpoint.partition("/")
        host, _, port = address.split("#")[0].rpartition(":")
        if protocol not in ("tcp", "tls", "ws") or not port.isdigit():
            continue
        with contextlib.suppress(OSError), socket.create_connection(
                (host.strip("[]"), int(port)), timeout=0.5):
            return endpoint
    return None


def _refusal(endpoint: str, exc: zenoh.ZError, options: ZenohOptions) -> SessionRefusedError:
    source = options.source()
    named = f" ({source[0]})" if source else ""
    return SessionRefusedError(
        f"the Zenoh router at {endpoint} refused this session: check the TLS certificates "
        f"and the user name and password of the Zenoh config{named}, and that the "
        f"endpoint's protocol (tcp/, tls/) is the router's ({clean_error(exc)})")


def _with_retry(config: zenoh.Config) -> zenoh.Config:
    """``config`` with :data:`CLIENT_RETRY` as ``connect/retry`` unless it sets its own."""
    if is_default(config, "connect/retry"):
        insert(config, "connect/retry", CLIENT_RETRY)
    return config


def open_client(connect: str | list[str] | None = None, timeout_s: float = 10.0,
                zenoh_options: ZenohOptions | None = None) -> zenoh.Session:
    """Open a client-mode session, retrying until a router answers or ``timeout_s`` passes.

    Retrying lets an agent start before (or together with) its server. With a Zenoh config
    in use, a router that is reachable but keeps refusing the session (wrong certificate or
    password) ends the wait at once with :class:`SessionRefusedError`.
    """
    options = zenoh_options or ZenohOptions()
    endpoints = configured_endpoints(
        session_config("client", connect=connect, zenoh_options=options), "connect/endpoints",
        "client")
    deadline = time.monotonic() + timeout_s
    refusals = 0
    while True:
        try:
            return close_at_exit(zenoh.open(_with_retry(
                session_config("client", connect=connect, zenoh_options=options))))
        except zenoh.ZError as exc:
            listening = _reachable(endpoints) if options.active else None
            refusals = refusals + 1 if listening else 0
            if listening and refusals >= REFUSALS_BEFORE_GIVING_UP:
                raise _refusal(listening, exc, options) from None
            if time.monotonic() >= deadline:
                if listening or (listening := _reachable(endpoints)):
                    raise _refusal(listening, exc, options) from None
                raise RouterUnreachableError(
                    f"no Zenoh router at {endpoints} within {timeout_s:g}s "
                    f"({clean_error(exc)})") from None
            time.sleep(0.2)  # a router that is still starting; try again


def free_loopback_endpoint(protocol: str = "tcp") -> str:
    """A ``PROTOCOL/127.0.0.1:PORT`` endpoint (tcp or tls) whose port was free a moment ago."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"{protocol}/127.0.0.1:{s.getsockname()[1]}"


def add_server_endpoint_argument(parser: argparse.ArgumentParser, flag: str = "--connect"
                                 ) -> None:
    """Add the flags a client process reaches its server with: ``--connect`` (the Zenoh
    endpoints) and the Zenoh configuration flags of :func:`add_zenoh_arguments`."""
    parser.add_argument(flag, default=None,
                        help=f"Zenoh endpoint(s) of the server, comma-separated (env "
                        f"{CONNECT_ENV}; default {DEFAULT_ENDPOINT})")
    add_zenoh_arguments(parser)
