"""Where a subscriber's callback leaves payloads for the client's thread.

The callback only appends (it never blocks); the client takes payloads off with a timeout.
:class:`Inbox` is bounded by a number of payloads and of bytes: when full it drops the
oldest and counts them (an observer's gaps are then refilled from the server's history).
``Inbox(None, None)`` is unbounded, for the lossless frame stream of a commanding client.
"""

from __future__ import annotations

import queue
import threading

import zenoh

from acs_bridge.wake_queue import WakeQueue


class Inbox:
    """Payloads of one subscription, oldest first, within ``max_items`` and ``max_bytes``.

    A :class:`~acs_bridge.wake_queue.WakeQueue` (fast wake-ups for the lockstep round trip,
    safe against signals) with the counts beside it; the callback itself takes the oldest
    payloads off when over a bound.
    """

    def __init__(self, max_items: int | None = None, max_bytes: int | None = None) -> None:
        if (max_items is not None and max_items < 1) or (max_bytes is not None
                                                         and max_bytes < 1):
            raise ValueError("an inbox must hold at least one payload and one byte")
        self.max_items, self.max_bytes = max_items, max_bytes
        self._items: WakeQueue[bytes] = WakeQueue()
        self._count = self._bytes = 0
        self._lock = threading.Lock()
        self.dropped = 0
        """Payloads dropped because the inbox was full."""
        self.received = 0
        """Payloads received in all."""

    def on_sample(self, sample: zenoh.Sample) -> None:
        """Zenoh callback: keep the payload (dropping the oldest if over a bound)."""
        self.put(sample.payload.to_bytes())

    def put(self, payload: bytes) -> None:
        """Keep ``payload``, dropping the oldest ones beyond the bounds."""
        with self._lock:
            self._count += 1
            self._bytes += len(payload)
            self.received += 1
        self._items.put(payload)
        while self._count > 1 and self._over():
            if self._take() is None:
                break
            self.dropped += 1

    def _over(self) -> bool:
        return ((self.max_items is not None and self._count > self.max_items)
                or (self.max_bytes is not None and self._bytes > self.max_bytes))

    def _take(self, timeout_s: float = 0.0) -> bytes | None:
        try:
            payload = (self._items.get(timeout=timeout_s) if timeout_s > 0
                       else self._items.get_nowait())
        except queue.Empty:
            return None
        with self._lock:
            self._count -= 1
            self._bytes -= len(payload)
        return payload

    def get(self, timeout_s: float = 0.0) -> bytes | None:
        """The oldest payload, waiting up to ``timeout_s`` for one; None if none came."""
        return self._take(timeout_s)

    def clear(self) -> None:
        """Forget every payload held."""
        while self._take() is not None:
            pass

    def __len__(self) -> int:
        return self._count
