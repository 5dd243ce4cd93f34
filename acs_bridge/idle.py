"""Idle exit: a server that has seen no client for a while stops (``acs-server --idle-timeout``).

A client is "seen" when it sends anything (a command, a query: ``info``, ``reset``,
``latest``) and for as long as one of the watched publishers (the server's ``frame`` and
``monitor`` publishers) has a matching subscriber anywhere on the Zenoh network
(``Publisher.matching_status``, zenoh-python 1.x). A launcher killed so hard that its children
were not told (no parent-death signal off Linux, a host gone) thus never leaves a server
running for ever: its agent, evaluator and visualiser go away, and the server follows.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import zenoh

CHECK_EVERY_S = 0.5
"""How often the publishers' matching status is asked (it is a call into Zenoh)."""


class IdleWatch:
    """Tells when no client has been seen for ``idle_s`` seconds (never if ``idle_s`` is
    None); the host calls :meth:`seen` on every message and :meth:`expired` in its loop."""

    def __init__(self, idle_s: float | None, publishers: Sequence[zenoh.Publisher]) -> None:
        self.idle_s = idle_s
        self.publishers = tuple(publishers)
        self.last_seen = time.monotonic()
        """When a client was last seen (``time.monotonic``)."""
        self._checked = 0.0

    def seen(self) -> None:
        """A client sent something just now."""
        self.last_seen = time.monotonic()

    def expired(self) -> bool:
        """Whether ``idle_s`` seconds have passed without a message or a subscriber."""
        if self.idle_s is None:
            return False
        now = time.monotonic()
        if now - self._checked < CHECK_EVERY_S:
            return False
        self._checked = now
        if any(p.matching_status.matching for p in self.publishers):
            self.last_seen = now
        return now - self.last_seen >= self.idle_s
