"""Whether the server is there, and which run it serves: its liveliness tokens.

A server holds the Zenoh liveliness token ``acs/<sim>/alive/<run>`` while it serves run
``<run>`` (new on every start). :class:`Presence` subscribes to ``acs/<sim>/alive/*`` with
history, so it learns of the token already there and of every token that appears or goes
away; its callback only queues ``(alive, run)`` pairs, which the client reads in its own
thread (:meth:`Presence.changes`). A token is only a hint: anyone may declare one, so the
client confirms a new run by asking ``info`` before it follows it.

:func:`engine_differences` says whether a new run can be followed at all: one with other
engine facts (UAVs, worlds, observation layout, speed range...) cannot.
"""

from __future__ import annotations

import queue
from dataclasses import fields

import zenoh

from acs_bridge import keys
from acs_bridge.engine import EngineInfo
from acs_bridge.wake_queue import WakeQueue

MAX_CHECKED_RUNS = 256
"""Run ids found not to be the server's that are remembered (so a junk token is asked
about once, not on every sight)."""


def engine_differences(old: EngineInfo, new: EngineInfo) -> list[str]:
    """Names of the :class:`EngineInfo` fields that differ (empty: a run can be followed)."""
    return [f.name for f in fields(EngineInfo) if getattr(old, f.name) != getattr(new, f.name)]


class Presence:
    """The liveliness tokens of one simulation's servers, as they come and go."""

    def __init__(self, session: zenoh.Session, sim: str) -> None:
        self._changes: WakeQueue[tuple[bool, str]] = WakeQueue()
        self._subscriber = session.liveliness().declare_subscriber(
            keys.all_alive(sim), self._on_sample, history=True)
        self.alive: set[str] = set()
        """Runs whose token is there now (as far as the changes read so far say)."""
        self._checked: dict[str, None] = {}

    def _on_sample(self, sample: zenoh.Sample) -> None:
        """Zenoh callback: queue the change, nothing else."""
        self._changes.put((sample.kind == zenoh.SampleKind.PUT,
                           keys.run_of_alive(str(sample.key_expr))))

    def changes(self) -> list[tuple[bool, str]]:
        """``(alive, run)`` for every token that appeared (True) or went (False) since the
        last call, oldest first."""
        out = []
        while True:
            try:
                alive, run = self._changes.get_nowait()
            except queue.Empty:
                return out
            (self.alive.add if alive else self.alive.discard)(run)
            out.append((alive, run))

    def checked(self, run: str) -> bool:
        """Whether ``run`` was already found not to be the server's run."""
        return run in self._checked

    def mark_checked(self, run: str) -> None:
        """Remember that ``run`` is not the server's (bounded: the oldest are forgotten)."""
        self._checked[run] = None
        while len(self._checked) > MAX_CHECKED_RUNS:
            del self._checked[next(iter(self._checked))]

    def close(self) -> None:
        """Undeclare the liveliness subscriber."""
        self._subscriber.undeclare()
