"""Serving the history off the stepping loop, within budgets per client and in all.

A ``history`` reply can carry megabytes (``info.history.reply_bytes``); encoding and sending
it on the server's one stepping loop would hold every tick back while it goes out. The host
hands each history query to a :class:`HistoryService` instead: a thread of its own that
answers queries client by client in turn (round robin), each client within its byte rate
(``client_bytes_per_s``, a token bucket one second deep) and all of them within
``total_bytes_per_s``. A client waits when it is over its rate, so the others go first; one
that already has ``client_queries`` queries waiting gets the next one refused with ``busy``
(a reply-error, nothing published), :data:`BUSY_DELAY_S` later: a refusal at once would only
be asked again at once, and a flood of cheap round trips costs the server as much as a flood
of replies. At most :data:`HELD_REFUSALS` refusals wait; beyond, a query is dropped unanswered
(its asker sees no reply). A query's client is the Zenoh session that says it sent it (the
query's source info, which the reference client sets); queries that do not say share one
budget. docs/protocol.md, section 8.1.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

log = logging.getLogger("acs.server")

ANONYMOUS = "anonymous"
"""The client of the queries that carry no source info: they share one budget."""
BUSY_DELAY_S = 1.0
"""How long a query over its client's limit waits for its ``busy`` refusal."""
HELD_REFUSALS = 256
"""Most refusals waiting at once; a query beyond is dropped unanswered."""


def client_of(query: Any) -> str:
    """The client a query says it comes from: the Zenoh id of its session, or
    :data:`ANONYMOUS`."""
    info = getattr(query, "source_info", None)
    return str(info.source_id.zid) if info is not None else ANONYMOUS


class TokenBucket:
    """Bytes a sender may still send now: ``rate`` a second, at most ``rate`` saved up; a
    send may go into debt (a reply is never cut for the budget), paid back before the next."""

    def __init__(self, rate: float, now: float) -> None:
        self.rate = rate
        self.tokens = rate
        self._at = now

    def _fill(self, now: float) -> None:
        self.tokens = min(self.rate, self.tokens + (now - self._at) * self.rate)
        self._at = now

    def wait_s(self, now: float) -> float:
        """Seconds until a send is allowed (0: now)."""
        self._fill(now)
        return 0.0 if self.tokens > 0 else -self.tokens / self.rate

    def charge(self, size: int, now: float) -> None:
        """Count ``size`` bytes sent at ``now``."""
        self._fill(now)
        self.tokens -= size

    def full(self, now: float) -> bool:
        """Whether nothing was sent for a second or more (the bucket can be forgotten)."""
        self._fill(now)
        return self.tokens >= self.rate


class HistoryService:
    """Answers history queries on a thread of its own (see the module's docs).

    ``answer(query)`` sends one reply and returns its size in bytes; ``refuse(query, reason)``
    sends the ``busy`` reply-error. Both run on the service's thread."""

    def __init__(self, answer: Callable[[Any], int], refuse: Callable[[Any, str], None],
                 client_bytes_per_s: float, total_bytes_per_s: float, client_queries: int,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if not (client_bytes_per_s > 0 and total_bytes_per_s > 0 and client_queries >= 1):
            raise ValueError("history budgets must be positive (and client_queries >= 1)")
        self._answer, self._refuse, self._clock = answer, refuse, clock
        self.client_bytes_per_s = client_bytes_per_s
        self.client_queries = client_queries
        self._total = TokenBucket(total_bytes_per_s, clock())
        self._buckets: dict[str, TokenBucket] = {}
        self._waiting: dict[str, deque[Any]] = {}
        self._turns: deque[str] = deque()
        """Clients with waiting queries, in the order they get their next turn."""
        self._refusals: deque[tuple[float, Any]] = deque()
        """Queries over their client's limit and when their refusal is due, oldest first."""
        self._cond = threading.Condition()
        self._closed = False
        self.refused = 0
        """Queries refused with ``busy`` so far."""
        self._thread = threading.Thread(target=self._run, name="acs-history", daemon=True)
        self._thread.start()

    def submit(self, query: Any) -> None:
        """Queue ``query`` for its client (a Zenoh callback: never blocks); if its client
        already has ``client_queries`` waiting, queue its ``busy`` refusal instead."""
        client = client_of(query)
        dropped = False
        with self._cond:
            waiting = self._waiting.setdefault(client, deque())
            if self._closed:
                dropped = True
            elif len(waiting) < self.client_queries:
                waiting.append(query)
                if client not in self._turns:
                    self._turns.append(client)
            elif len(self._refusals) < HELD_REFUSALS:
                self._refusals.append((self._clock() + BUSY_DELAY_S, query))
            else:
                dropped = True
            if not waiting:
                del self._waiting[client]
            self._cond.notify()
        if dropped:
            with contextlib.suppress(Exception):
                query.drop()

    def _due_refusals(self, now: float) -> list[Any]:
        """The held queries whose refusal is due (lock held)."""
        due = []
        while self._refusals and self._refusals[0][0] <= now:
            due.append(self._refusals.popleft()[1])
        return due

    def _next(self) -> tuple[str, Any] | list[Any] | None:
        """The next query to answer (with its client), the first client in turn that is
        within its rate once the total rate allows; or the refusals that are due; None once
        closed. Called with the lock held."""
        while not self._closed:
            now = self._clock()
            if due := self._due_refusals(now):
                return due
            wait = self._total.wait_s(now)
            if wait == 0 and self._turns:
                waits = []
                for client in list(self._turns):
                    bucket = self._buckets.setdefault(
                        client, TokenBucket(self.client_bytes_per_s, now))
                    waits.append(bucket.wait_s(now))
                    if waits[-1] == 0:
                        self._turns.remove(client)
                        query = self._waiting[client].popleft()
                        if self._waiting[client]:
                            self._turns.append(client)   # its next query waits for its turn
                        else:
                            del self._waiting[client]
                        return client, query
                wait = min(waits)
            waits_for = [wait] if self._turns else []
            if self._refusals:
                waits_for.append(self._refusals[0][0] - now)
            self._cond.wait(timeout=max(0.0, min(waits_for)) if waits_for else None)
        return None

    def _run(self) -> None:
        while True:
            with self._cond:
                item = self._next()
            if item is None:
                return
            if isinstance(item, list):
                self._send_refusals(item)
                continue
            client, query = item
            try:
                size = self._answer(query)
            except Exception:   # a reply that cannot go out must not stop the service
                log.exception("history reply to %s failed", client)
                size = 0
            finally:
                with contextlib.suppress(Exception):
                    query.drop()
            with self._cond:
                now = self._clock()
                self._total.charge(size, now)
                self._buckets[client].charge(size, now)
                for name in [c for c, b in self._buckets.items()
                             if c not in self._waiting and b.full(now)]:
                    del self._buckets[name]   # idle clients are forgotten

    def _send_refusals(self, queries: list[Any]) -> None:
        for query in queries:
            self.refused += 1
            try:
                self._refuse(query, f"{self.client_queries} history queries of this client "
                             "were waiting already; ask again when one is answered")
            except Exception:
                log.exception("history refusal failed")

    def close(self, timeout_s: float = 5.0) -> None:
        """Stop answering; queries still waiting get no reply (their askers time out)."""
        with self._cond:
            self._closed = True
            left = [q for waiting in self._waiting.values() for q in waiting]
            left += [q for _, q in self._refusals]
            self._refusals.clear()
            self._waiting.clear()
            self._turns.clear()
            self._cond.notify_all()
        for query in left:
            with contextlib.suppress(Exception):
                query.drop()
        self._thread.join(timeout_s)
