"""Which run of a simulation a client follows: :class:`RunFollower`.

The follower reads the liveliness changes of :class:`~acs_bridge.presence.Presence` on
every :meth:`~RunFollower.watch`. A token of a run other than the current one makes that run
a suspect; ``info`` is then asked (at most every :data:`RUN_CHECK_S`). If ``info`` names a
new run, the follower refuses it when its engine facts differ
(:class:`~acs_bridge.errors.IncompatibleRunError`) and otherwise hands its ``info`` to the
caller, who switches to it with :meth:`~RunFollower.follow` once it has dealt with the old
run's frames. A token whose run ``info`` does not confirm is junk: it is counted as a
``foreign_token`` rejection and never asked about again.
"""

from __future__ import annotations

import logging
import time

import zenoh

from acs_bridge import keys
from acs_bridge.errors import GatewayError, IncompatibleRunError
from acs_bridge.messages import RemoteInfo, info_from_message
from acs_bridge.presence import Presence, engine_differences
from acs_bridge.query import ask_once
from acs_bridge.rejects import Rejections

log = logging.getLogger("acs.client")

RUN_CHECK_S = 0.2
"""Shortest interval between two ``info`` queries about a run not yet confirmed."""
REFILL_TIMEOUT_S = 2.0
"""Deadline of one query made while following a run (``info``, ``latest``)."""


class RunFollower:
    """The run a client follows, its ``info``, and whether its server is there."""

    def __init__(self, session: zenoh.Session, sim: str, presence: Presence,
                 rejected: Rejections, info: RemoteInfo) -> None:
        self.session, self.sim, self.presence, self.rejected = session, sim, presence, rejected
        self.info = info
        """The ``info`` of the run being followed."""
        self.runs: list[str] = [info.run]
        """Every run followed, oldest first."""
        self.server_alive = True
        """False from the moment the current run's token goes until a run comes up."""
        self._suspects: set[str] = set()
        self._next_check = 0.0

    @property
    def run(self) -> str:
        """The id of the run being followed (``info.run``)."""
        return self.info.run

    def watch(self) -> RemoteInfo | None:
        """Read liveliness changes; the ``info`` of a new run to :meth:`follow` once ``info``
        confirms one, else None."""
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
        if self._suspects and time.monotonic() >= self._next_check:
            return self.check()
        return None

    def check(self) -> RemoteInfo | None:
        """Ask ``info`` now; the ``info`` of a new run to :meth:`follow`, else None.
        Raises :class:`IncompatibleRunError` if the new run has other engine facts."""
        self._next_check = time.monotonic() + RUN_CHECK_S
        try:
            info = ask_once(self.session, keys.info(self.sim), info_from_message,
                            self.rejected, REFILL_TIMEOUT_S)
        except GatewayError:
            return None
        if info is None:
            return None  # asked again after RUN_CHECK_S
        if info.run == self.run:
            for run in self._suspects:
                self.presence.mark_checked(run)
                self.rejected.reject("foreign_token", f"a liveliness token for run {run[:40]!r}")
            self._suspects.clear()
            return None
        differ = engine_differences(self.info.engine, info.engine)
        if differ:
            raise IncompatibleRunError(
                f"acs/{self.sim} restarted as run {info.run} with other engine facts than run "
                f"{self.run} ({', '.join(differ)} differ); refusing to follow it")
        self._suspects.clear()
        return info

    def follow(self, info: RemoteInfo) -> None:
        """Switch to run ``info.run`` (an ``info`` that :meth:`watch` or :meth:`check` gave)."""
        old = self.run
        self.info = info
        self.runs.append(info.run)
        self.server_alive = True
        log.warning("acs/%s: new run %s (was %s): following it", self.sim, info.run, old)
