"""How a :class:`~acs_bridge.client.Client` follows the server's runs (a mixin of it).

The client reads the liveliness changes of :class:`~acs_bridge.presence.Presence` on every
wait. A token of a run other than the current one makes that run a suspect; ``info`` is then
asked (at most every :data:`RUN_CHECK_S`), and if it names a new run the client adopts it:
it refuses one with other engine facts (:class:`~acs_bridge.errors.IncompatibleRunError`),
else it switches ``info`` and either queues the new run's current frame (commanding client)
or follows the new run from its ``seq`` 0 (observer), after handing over whatever the inbox
still held of the old run. A token whose run ``info`` does not confirm is junk: it is counted
as a ``foreign_token`` rejection and never asked about again.
"""

from __future__ import annotations

import logging
import time
from collections import deque
from typing import TYPE_CHECKING

from acs_bridge import keys
from acs_bridge.errors import GatewayError, IncompatibleRunError
from acs_bridge.messages import Frame, RemoteInfo, info_from_message
from acs_bridge.presence import engine_differences
from acs_bridge.query import ask_once

if TYPE_CHECKING:
    import zenoh

    from acs_bridge.inbox import Inbox
    from acs_bridge.observer import GapFiller
    from acs_bridge.presence import Presence
    from acs_bridge.rejects import Rejections

log = logging.getLogger("acs.client")

RUN_CHECK_S = 0.2
"""Shortest interval between two ``info`` queries about a run not yet confirmed."""
REFILL_TIMEOUT_S = 2.0
"""Deadline of one query made while following a run (``info``, ``latest``, ``history``)."""


class RunFollowing:
    """The run-following part of :class:`~acs_bridge.client.Client` (see the module doc);
    the client provides the attributes below, ``_place``, and ``_decode`` and ``_reply_frame``
    (:class:`~acs_bridge.frame_check.FrameChecking`)."""

    sim: str
    info: RemoteInfo
    runs: list[str]
    session: zenoh.Session
    presence: Presence
    rejected: Rejections
    server_alive: bool
    _inbox: Inbox
    _filler: GapFiller | None
    _pending: deque[Frame]
    _need_latest: bool
    _suspects: set[str]
    _next_check: float
    _last_seq: int
    _last_arrival: float
    _last_tail: float

    @property
    def run(self) -> str:
        """The id of the run being followed (``info.run``)."""
        return self.info.run

    def _watch_runs(self) -> None:
        """Read liveliness changes; confirm a new run with ``info`` and follow it."""
        for alive, run in self.presence.changes():
            if not alive:
                if run == self.run and self.server_alive:
                    self.server_alive = False
                    log.warning("acs/%s: the server of run %s is gone; waiting for it to come "
                                "back", self.sim, run)
            elif run == self.run:
                self.server_alive = True
            elif not self.presence.checked(run):
                self._suspects.add(run)
        if self._need_latest:
            self._queue_latest()
        if self._suspects and time.monotonic() >= self._next_check:
            self._check_run()

    def _check_run(self) -> None:
        """Ask ``info`` whether a new run serves this simulation; follow it if so."""
        self._next_check = time.monotonic() + RUN_CHECK_S
        try:
            info = ask_once(self.session, keys.info(self.sim), info_from_message,
                            self.rejected, REFILL_TIMEOUT_S)
        except GatewayError:
            return
        if info is None:
            return  # asked again after RUN_CHECK_S
        if info.run == self.run:
            for run in self._suspects:
                self.presence.mark_checked(run)
                self.rejected.reject("foreign_token", f"a liveliness token for run {run[:40]!r}")
        else:
            self._adopt(info)
        self._suspects.clear()

    def _adopt(self, info: RemoteInfo) -> None:
        """Follow run ``info.run`` (see the module doc)."""
        differ = engine_differences(self.info.engine, info.engine)
        if differ:
            raise IncompatibleRunError(
                f"acs/{self.sim} restarted as run {info.run} with other engine facts than run "
                f"{self.run} ({', '.join(differ)} differ); refusing to follow it")
        old = self.run
        stash = self._flush_run() if self._filler is not None else []
        self.info = info
        self.runs.append(info.run)
        self.server_alive = True
        log.warning("acs/%s: new run %s (was %s): following it", self.sim, info.run, old)
        if self._filler is not None:
            self._filler.new_run(info.run)
            self._last_arrival = self._last_tail = time.monotonic()
            for frame in stash:
                self._place(frame)
            return
        self._last_seq = -1
        self._pending.clear()
        self._need_latest = True
        self._queue_latest()

    def _flush_run(self) -> list[Frame]:
        """Observer, before a new run: hand what the inbox holds of the old run to the filler;
        return the frames of other runs."""
        filler, stash = self._filler, []
        while (payload := self._inbox.get()) is not None:
            frame = self._decode(payload)
            if frame is None:
                continue
            if frame.run != self.run:
                stash.append(frame)
                continue
            filler.settle()  # type: ignore[union-attr]
            filler.place(frame)  # type: ignore[union-attr]
        filler.settle()  # type: ignore[union-attr]
        return stash

    def _queue_latest(self) -> None:
        """Commanding, after a new run: the server's current frame is the next one."""
        try:
            frame = ask_once(self.session, keys.latest(self.sim), self._reply_frame,
                             self.rejected, REFILL_TIMEOUT_S)
        except GatewayError:
            frame = None
        if frame is None or frame.run != self.run:
            return  # asked again on the next wait
        self._need_latest = False
        self._pending.append(frame)

