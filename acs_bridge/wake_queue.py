"""A thread-safe FIFO whose timed ``get`` survives signals (use it instead of ``SimpleQueue``).

CPython 3.11's ``queue.SimpleQueue.get(timeout=...)`` blocks forever when a signal handler
runs during the wait and outlasts the time left: after the handler it waits again with the
negative remainder, which the lock takes as "no timeout". A process whose main thread polls a
``SimpleQueue`` then never sees its stop request (SIGTERM sets the flag, the loop never checks
it): measured here, an ``acs-server`` orphaned by a SIGKILLed ``acs-up`` hung this way, and
``tests/test_wake_queue.py`` reproduces it. :class:`WakeQueue` keeps the items in a
``collections.deque`` and waits on a plain lock, whose timed ``acquire`` recomputes the time
left after signal handlers and gives up when none is left.
"""

from __future__ import annotations

import collections
import contextlib
import queue
import threading
import time
from typing import Generic, TypeVar

T = TypeVar("T")


class WakeQueue(Generic[T]):
    """Unbounded FIFO for many producers and one consumer; ``get`` raises ``queue.Empty``."""

    def __init__(self) -> None:
        self._items: collections.deque[T] = collections.deque()
        self._ready = threading.Lock()
        """Released by ``put`` to wake a waiting ``get``; held while nothing new arrived."""
        self._ready.acquire()

    def put(self, item: T) -> None:
        """Append ``item`` and wake the consumer."""
        self._items.append(item)
        with contextlib.suppress(RuntimeError):   # already released: the consumer wakes anyway
            self._ready.release()

    def get(self, timeout: float | None = None) -> T:
        """The oldest item, waiting up to ``timeout`` seconds (None: for ever)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            try:
                return self._items.popleft()
            except IndexError:
                pass
            if deadline is None:
                self._ready.acquire()
                continue
            left = deadline - time.monotonic()
            if left <= 0 or not self._ready.acquire(timeout=left):
                try:
                    return self._items.popleft()
                except IndexError:
                    raise queue.Empty from None

    def get_nowait(self) -> T:
        """The oldest item, or ``queue.Empty`` at once."""
        try:
            return self._items.popleft()
        except IndexError:
            raise queue.Empty from None

    def empty(self) -> bool:
        """Whether no item is waiting (a snapshot)."""
        return not self._items

    def qsize(self) -> int:
        """Items waiting (a snapshot)."""
        return len(self._items)
