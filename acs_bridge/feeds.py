"""Where a client's next frame comes from: the ``frame`` stream or an observer's ``monitor``.

A feed takes the payloads a subscriber left in an :class:`~acs_bridge.inbox.Inbox`, checks
them (:class:`~acs_bridge.frame_check.FrameChecker`) and hands frames over one by one
(:meth:`poll`). When the client follows a new run it tells its feed before the switch
(:meth:`end_run`, while the checker still answers for the old run) and after it
(:meth:`start_run`).

- :class:`FrameFeed` (commanding and plain listen-only clients): the lossless ``frame``
  stream, newest ``seq`` only; after a new run the server's current frame comes first (so an
  agent answers it, and a lockstep server waiting at frame 0 never deadlocks).
- :class:`MonitorFeed` (observers): the lossy ``monitor`` stream through a
  :class:`~acs_bridge.observer.GapFiller`, so every frame of a run comes in order; when the
  stream has been quiet for :data:`TAIL_S` the filler asks for anything newer.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Callable

from acs_bridge.frame_check import FrameChecker
from acs_bridge.inbox import Inbox
from acs_bridge.messages import Frame
from acs_bridge.observer import GapFiller

TAIL_S = 1.0
"""An observer with no frame for this long asks the history for newer ones."""


class Feed(ABC):
    """A client's source of frames; both feeds share the inbox, the checker, and frames
    handed back."""

    def __init__(self, inbox: Inbox, check: FrameChecker) -> None:
        self.inbox = inbox
        """The payloads the subscriber left."""
        self._check = check
        self._pending: deque[Frame] = deque()

    def put_back(self, frame: Frame) -> None:
        """Hand ``frame`` over again, first, on the next :meth:`poll`."""
        self._pending.appendleft(frame)

    def reset(self, frame: Frame) -> None:
        """A reset answered with ``frame``: what was queued belongs to the previous episode."""
        self._pending.clear()
        self.inbox.clear()

    @abstractmethod
    def poll(self, wait_s: float) -> Frame | None:
        """The next frame to hand over, waiting up to ``wait_s`` for one to arrive."""

    @abstractmethod
    def seen(self, frame: Frame) -> None:
        """The client got ``frame`` by a query (``latest``)."""

    @abstractmethod
    def end_run(self) -> list[Frame]:
        """Before the client follows a new run; frames to pass to :meth:`start_run`."""

    @abstractmethod
    def start_run(self, stash: list[Frame]) -> None:
        """After the client followed a new run."""


class FrameFeed(Feed):
    """The ``frame`` stream of a commanding or plain listen-only client (module doc);
    ``ask_latest`` is one query of the server's current frame (None: no answer)."""

    def __init__(self, inbox: Inbox, check: FrameChecker,
                 ask_latest: Callable[[], Frame | None]) -> None:
        super().__init__(inbox, check)
        self._ask_latest = ask_latest
        self._last_seq = -1
        self._need_latest = False

    def poll(self, wait_s: float) -> Frame | None:
        """The next frame to hand over, waiting up to ``wait_s`` for one to arrive."""
        if self._need_latest:
            self._queue_latest()
        if self._pending:
            return self._pending.popleft()
        payload = self.inbox.get(wait_s)
        while payload is not None:
            frame = self._check.read(payload)
            if frame is not None and (frame.seq or 0) > self._last_seq:
                self._last_seq = frame.seq or 0
                return frame
            payload = self.inbox.get()
        return None

    def seen(self, frame: Frame) -> None:
        """The client got ``frame`` by a query: only newer frames of the stream follow it."""
        self._last_seq = max(self._last_seq, frame.seq or 0)

    def reset(self, frame: Frame) -> None:
        """A reset answered with ``frame``: the stream goes on after it."""
        super().reset(frame)
        self._last_seq = frame.seq or 0

    def end_run(self) -> list[Frame]:
        """Before a new run: nothing of the old run is kept (the new run's frames come from
        its current one)."""
        return []

    def start_run(self, stash: list[Frame]) -> None:
        """After a new run: its current frame is the next one handed over."""
        self._last_seq = -1
        self._pending.clear()
        self._need_latest = True
        self._queue_latest()

    def _queue_latest(self) -> None:
        frame = self._ask_latest()
        if frame is None or frame.run != self._check.run:
            return  # asked again on the next poll
        self._need_latest = False
        self._pending.append(frame)


class MonitorFeed(Feed):
    """An observer's ``monitor`` stream, in order through ``filler`` (module doc)."""

    def __init__(self, inbox: Inbox, check: FrameChecker, filler: GapFiller) -> None:
        super().__init__(inbox, check)
        self._filler = filler
        self._last_arrival = self._last_tail = time.monotonic()

    def poll(self, wait_s: float) -> Frame | None:
        """The next frame in order, waiting up to ``wait_s`` for one to arrive."""
        if self._pending:
            return self._pending.popleft()
        frame = self._filler.take()
        if frame is not None:
            return frame
        payload = self.inbox.get(wait_s)
        while payload is not None:
            frame = self._check.read(payload)
            if frame is not None:
                self._last_arrival = time.monotonic()
                out = self._place(frame)
                if out is not None:
                    return out
            payload = self.inbox.get()
        now = time.monotonic()
        if now - self._last_arrival >= TAIL_S and now - self._last_tail >= TAIL_S:
            self._last_tail = now
            self._filler.tail()
            return self._filler.take()
        return None

    def seen(self, frame: Frame) -> None:
        """The client got ``frame`` by a query: the filler's order does not change."""

    def end_run(self) -> list[Frame]:
        """Before a new run: hand what the inbox holds of the old run to the filler; return
        the frames of other runs (for :meth:`start_run`)."""
        stash = []
        while (payload := self.inbox.get()) is not None:
            frame = self._check.decode(payload)
            if frame is None:
                continue
            if frame.run != self._check.run:
                stash.append(frame)
                continue
            self._give(frame)
        self._filler.settle()
        return stash

    def start_run(self, stash: list[Frame]) -> None:
        """After a new run: follow it from its ``seq`` 0, starting with ``stash``."""
        self._filler.new_run(self._check.run)
        self._last_arrival = self._last_tail = time.monotonic()
        for frame in stash:
            self._give(frame)

    def _give(self, frame: Frame) -> None:
        """Give a live frame of the current run to the filler (after any refill due)."""
        self._filler.settle()
        self._filler.place(frame)

    def _place(self, frame: Frame) -> Frame | None:
        """Give a live frame to the filler; the next frame in order, if any."""
        self._give(frame)
        return self._filler.take()
