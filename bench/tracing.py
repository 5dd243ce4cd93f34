"""Timestamps at the phase boundaries of a lockstep tick, in the server and in the client.

:mod:`bench.lockstep_budget` wraps a few gateway functions (named in :data:`SERVER_MARKS` and
:data:`CLIENT_MARKS`) so that each call records ``time.monotonic()`` before and/or after it.
``CLOCK_MONOTONIC`` is one clock for every process of a host, so the server's marks and the
client's interleave into one timeline per tick. Nothing here runs in the gateway itself: the
wrapping is done only in the benchmark's processes, and undone afterwards.
"""

from __future__ import annotations

import functools
import importlib
import itertools
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Mark:
    """Record ``before`` and/or ``after`` around calls of ``module.owner.attribute``."""

    module: str
    """Module that holds the function (or the class that holds it)."""
    path: str
    """``attribute`` of the module, or ``Class.attribute``."""
    before: str | None
    """Name recorded when a call starts (None: nothing)."""
    after: str | None
    """Name recorded when a call returns (None: nothing)."""


SERVER_MARKS = (
    Mark("acs_bridge.host", "Host._on_command_sample", "cmd_callback", None),
    Mark("acs_bridge.host", "Host._handle", "cmd_dequeued", "cmd_handled"),
    Mark("acs_bridge.host", "command_from_bytes", None, "cmd_decoded"),
    Mark("acs_bridge.stepper", "CommandBook.validate", None, "cmd_validated"),
    Mark("acs_bridge.host", "Host._step", "step_start", None),
    Mark("acs_bridge.stepper", "CommandBook.take", None, "cmds_taken"),
    Mark("acs_bridge.stepper", "Stepper._frame", "engine_stepped", None),
    Mark("acs_bridge.messages", "Frame.to_bytes", "frame_built", "frame_encoded"),
    Mark("acs_bridge.history", "HistoryRing.add", None, "frame_kept"),
)
"""Where the server's marks are taken (the host loop of ``python -m apps.server``)."""

CLIENT_MARKS = (
    Mark("acs_bridge.messages", "Command.to_bytes", "send", "cmd_encoded"),
    Mark("acs_bridge.inbox", "Inbox.on_sample", "frame_callback", None),
    Mark("acs_bridge.inbox", "Inbox.get", None, "frame_dequeued"),
    Mark("acs_bridge.frame_check", "read_frame", None, "frame_read"),
    Mark("acs_bridge.client", "Client.step", None, "returned"),
)
"""Where the client's marks are taken (:class:`acs_bridge.client.Client`)."""

PHASES = (
    ("send", "cmd_encoded", "client: command encode"),
    ("cmd_encoded", "cmd_callback", "client put, transport, server's Zenoh callback"),
    ("cmd_callback", "cmd_dequeued", "server: callback to main thread (queue wake-up)"),
    ("cmd_dequeued", "cmd_decoded", "server: command decode"),
    ("cmd_decoded", "cmd_validated", "server: command validation"),
    ("cmd_validated", "cmd_handled", "server: ownership and staging"),
    ("cmd_handled", "step_start", "server: loop bookkeeping"),
    ("step_start", "cmds_taken", "server: take staged commands"),
    ("cmds_taken", "engine_stepped", "server: engine step (+ gateway events)"),
    ("engine_stepped", "frame_built", "server: frame object"),
    ("frame_built", "frame_encoded", "server: frame encode"),
    ("frame_encoded", "frame_kept", "server: history ring"),
    ("frame_kept", "frame_callback", "server put, transport, client's Zenoh callback"),
    ("frame_callback", "frame_dequeued", "client: callback to main thread (queue wake-up)"),
    ("frame_dequeued", "frame_read", "client: frame decode and check"),
    ("frame_read", "returned", "client: hand-over"),
)
"""(from mark, to mark, what happens in between), in the order of one lockstep tick."""


class Tracer:
    """Collects (name, monotonic time) marks from wrapped functions."""

    def __init__(self) -> None:
        self.marks: list[tuple[str, float]] = []
        self._undo: list[Callable[[], None]] = []

    def install(self, marks: tuple[Mark, ...]) -> None:
        """Wrap every function of ``marks`` (undone by :meth:`remove`)."""
        for mark in marks:
            self._wrap(mark)

    def _wrap(self, mark: Mark) -> None:
        owner: Any = importlib.import_module(mark.module)
        *outer, attribute = mark.path.split(".")
        for name in outer:
            owner = getattr(owner, name)
        original = getattr(owner, attribute)
        record = self.marks.append
        clock = time.monotonic

        @functools.wraps(original)
        def traced(*args: Any, **kwargs: Any) -> Any:
            if mark.before:
                record((mark.before, clock()))
            result = original(*args, **kwargs)
            if mark.after:
                record((mark.after, clock()))
            return result

        setattr(owner, attribute, traced)
        self._undo.append(lambda: setattr(owner, attribute, original))

    def remove(self) -> None:
        """Put every wrapped function back."""
        while self._undo:
            self._undo.pop()()

    def save(self, path: str) -> None:
        """Write the marks to ``path`` (``.npz``: names and times)."""
        names = np.array([m[0] for m in self.marks], dtype=object)
        times = np.array([m[1] for m in self.marks], dtype=np.float64)
        np.savez(path, names=names.astype(str), times=times)


def load_marks(path: str) -> list[tuple[str, float]]:
    """The marks :meth:`Tracer.save` wrote."""
    with np.load(path) as data:
        return list(zip(data["names"].tolist(), data["times"].tolist(), strict=True))


def ticks(marks: list[tuple[str, float]]) -> np.ndarray:
    """(ticks, len(PHASES) + 1) times of every complete tick, one column per mark of
    :data:`PHASES` in order; a tick is complete when every mark came, once, in order after
    its ``send`` (extra calls of a wrapped function, e.g. a history refill, are ignored)."""
    order = [PHASES[0][0], *(phase[1] for phase in PHASES)]
    rows: list[list[float]] = []
    current: dict[str, float] = {}
    for name, at in sorted(marks, key=lambda m: m[1]):
        if name == order[0]:
            current = {name: at}
        elif name in order and current and name not in current:
            current[name] = at
        if name == order[-1] and len(current) == len(order):
            row = [current[key] for key in order]
            if all(a <= b for a, b in itertools.pairwise(row)):
                rows.append(row)
            current = {}
    return np.array(rows, dtype=np.float64).reshape(-1, len(order))
