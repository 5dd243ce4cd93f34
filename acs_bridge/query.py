"""Asking the server: one query, every reply checked, junk replies skipped.

Anything on the network can answer a query (another process may declare a queryable on the
same key), so :func:`ask` asks for every reply (no consolidation), parses each, counts and
skips those that do not parse, and returns the first that does. A reply-error carrying a
valid ``error`` message becomes a :class:`~acs_bridge.errors.GatewayError`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TypeVar

import zenoh

from acs_bridge.errors import GatewayError, GatewayTimeoutError
from acs_bridge.messages import error_from_bytes
from acs_bridge.rejects import Rejections
from acs_bridge.schema import ProtocolError

T = TypeVar("T")

RETRY_S = 0.05
"""Pause between two queries that no server answered (it may still be starting)."""
TRY_S = 2.0
"""Longest wait of one try of a query that may be repeated (``info``, ``latest``)."""
ZENOH_TIMEOUT = b"Timeout"
"""The reply-error zenoh itself gives when a queryable received a query and did not answer
in time: a server got it, so it is not junk, and a state-changing query is not resent."""


def ask_once(session: zenoh.Session, selector: str, parse: Callable[[bytes], T],
             rejections: Rejections, timeout_s: float, payload: bytes | None = None,
             source: zenoh.SourceInfo | None = None) -> T | None:
    """The first reply to one query that ``parse`` accepts, or None if none came;
    ``source`` says which entity asks (the server budgets history queries by it)."""
    return _try(session, selector, parse, rejections, timeout_s, payload, source)[0]


def _try(session: zenoh.Session, selector: str, parse: Callable[[bytes], T],
         rejections: Rejections, timeout_s: float, payload: bytes | None,
         source: zenoh.SourceInfo | None = None) -> tuple[T | None, bool]:
    """:func:`ask_once`'s answer, and whether a server received the query unanswered."""
    replies = session.get(selector, payload=payload, timeout=max(0.05, timeout_s),
                          consolidation=zenoh.ConsolidationMode.NONE, source_info=source)
    refusal: GatewayError | None = None
    received = False
    for reply in replies:
        if reply.ok is not None:
            try:
                return parse(reply.ok.payload.to_bytes()), True
            except ProtocolError as exc:
                rejections.reject(exc.code, f"reply on {selector}: {exc.reason}")
            continue
        body = reply.err.payload.to_bytes()
        if body == ZENOH_TIMEOUT:
            received = True
            continue
        try:
            error = error_from_bytes(body)
        except ProtocolError as exc:
            rejections.reject(exc.code, f"error reply on {selector}: {exc.reason}")
            continue
        refusal = refusal or GatewayError(error["code"], error["reason"])
    if refusal is not None:
        raise refusal
    return None, received


def ask(session: zenoh.Session, selector: str, parse: Callable[[bytes], T],
        rejections: Rejections, timeout_s: float, payload: bytes | None = None,
        changes_state: bool = False) -> T:
    """:func:`ask_once`, retried until ``timeout_s`` passes (then
    :class:`~acs_bridge.errors.GatewayTimeoutError`).

    A query no server received (none is up yet) is always retried. One that a server
    received and did not answer in time is retried in tries of :data:`TRY_S` when it only
    reads; with ``changes_state`` (a reset) each try waits all the time left and it is never
    resent once received, so a slow server is not reset twice."""
    deadline = time.monotonic() + timeout_s
    while True:
        remaining = deadline - time.monotonic()
        try_s = remaining if changes_state else min(remaining, TRY_S)
        got, received = _try(session, selector, parse, rejections, try_s, payload)
        if got is not None:
            return got
        if received and changes_state:
            raise GatewayTimeoutError(f"a server received {selector} but did not answer "
                                      f"within {timeout_s:g}s (not sent again)")
        if time.monotonic() >= deadline:
            raise GatewayTimeoutError(f"no server answered {selector} within {timeout_s:g}s")
        time.sleep(RETRY_S)  # not yet routed: the server may still be starting
