"""Commands shed per sender before they queue: one sender's flood never delays another's
commands or the tick.

The server's Zenoh callback hands every command to the stepping loop's queue. Without a bound,
an allowed identity publishing stale or junk commands on its own key as fast as it can fills
that queue: every other agent's command and every tick waits behind the backlog, and memory
grows with it. :class:`IngressGate` counts, per sender (the ``<agent>`` chunk of the command
key), the commands queued and not yet handled; a command beyond :data:`PER_SENDER` of them is
dropped in the callback, before it is copied into the queue, and counted. The loop reports
what was shed at most once a second (log line and ``acs_server_commands_shed_total``); a
sender that stays within the bound (a legitimate agent sends one command a tick) never loses
one. docs/protocol.md, section 9.1.
"""

from __future__ import annotations

import threading
import time

PER_SENDER = 32
"""Commands of one sender that may wait in the server's queue."""


class IngressGate:
    """The per-sender bound of commands waiting for the stepping loop."""

    def __init__(self, per_sender: int = PER_SENDER) -> None:
        self.per_sender = per_sender
        self._waiting: dict[str, int] = {}
        self._shed: dict[str, int] = {}
        self._lock = threading.Lock()
        self._reported = time.monotonic()
        self.shed_total = 0
        """Commands dropped so far."""

    def admit(self, sender: str) -> bool:
        """A command of ``sender`` arrives (the Zenoh callback): whether it may queue."""
        with self._lock:
            waiting = self._waiting.get(sender, 0)
            if waiting >= self.per_sender:
                self._shed[sender] = self._shed.get(sender, 0) + 1
                self.shed_total += 1
                return False
            self._waiting[sender] = waiting + 1
            return True

    def done(self, sender: str) -> None:
        """A queued command of ``sender`` was taken by the loop."""
        with self._lock:
            left = self._waiting.get(sender, 0) - 1
            if left > 0:
                self._waiting[sender] = left
            else:
                self._waiting.pop(sender, None)

    def shed_report(self, every_s: float = 1.0) -> dict[str, int]:
        """Commands shed per sender since the last report, once ``every_s`` has passed (else
        and when none were, an empty dict)."""
        now = time.monotonic()
        with self._lock:
            if not self._shed or now - self._reported < every_s:
                return {}
            shed, self._shed, self._reported = self._shed, {}, now
        return shed
