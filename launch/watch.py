"""Watching several children at once: which one ended first, and how (the launchers).

A launcher (``acs-train``, ``acs-eval``, ``acs-demo``) waits for its main child (the trainer,
the evaluator) but must also notice any other child dying, or it would wait for output that
never comes. :func:`first_exit` waits until any of its children has exited and returns a
:class:`ChildExit` naming it; ``str()`` of one reads like "the agent exited with status 2" or
"the trainer was killed by SIGKILL", the words every launcher prints.
"""

from __future__ import annotations

import signal
import subprocess
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass

POLL_S = 0.1
"""Seconds between two looks at the children."""

SERVER_IDLE_EXIT_S = 60
"""``acs-server --idle-timeout`` the launchers give their server: should the launcher and its
other children vanish without the server being told (the parent-death signal is Linux-only),
the server exits after this many seconds without a client."""


def describe_exit(code: int) -> str:
    """How a process ended, from its ``Popen.returncode``: "exited with status 2" or "was
    killed by SIGKILL" (a negative code is the signal that killed it)."""
    if code >= 0:
        return f"exited with status {code}"
    try:
        name = signal.Signals(-code).name
    except ValueError:
        name = f"signal {-code}"
    return f"was killed by {name}"


@dataclass(frozen=True)
class ChildExit:
    """A child that has exited: its name (as the launcher calls it) and its exit code."""

    name: str
    """The launcher's name of the child ("server", "agent", ...)."""
    code: int
    """``Popen.returncode``: the exit status, or minus the signal that killed it."""

    @property
    def ok(self) -> bool:
        """Whether it exited with status 0."""
        return self.code == 0

    def __str__(self) -> str:
        return f"the {self.name} {describe_exit(self.code)}"


def first_exit(children: Mapping[str, subprocess.Popen], timeout_s: float | None = None,
               stop: threading.Event | None = None) -> ChildExit | None:
    """Wait until one of ``children`` (name -> process) has exited and return it (the first
    in ``children``'s order if several have); None once ``timeout_s`` has passed or ``stop``
    is set first."""
    deadline = None if timeout_s is None else time.monotonic() + timeout_s
    while True:
        for name, proc in children.items():
            code = proc.poll()
            if code is not None:
                return ChildExit(name, code)
        if deadline is not None and time.monotonic() >= deadline:
            return None
        if stop is not None:
            if stop.wait(POLL_S):
                return None
        else:
            time.sleep(POLL_S)


class ChildFailedError(RuntimeError):
    """A child a launcher depends on ended before the launcher's job was done."""


def wait_for(children: Mapping[str, subprocess.Popen], main: str) -> ChildExit:
    """Wait until the child named ``main`` exits and return how; raise
    :class:`ChildFailedError` naming the child if another one exits first."""
    order = {main: children[main], **{n: p for n, p in children.items() if n != main}}
    ended = first_exit(order)
    assert ended is not None   # no deadline, no stop event
    if ended.name != main:
        raise ChildFailedError(f"{ended} before the {main} was done")
    return ended


def failed_exits(children: Mapping[str, subprocess.Popen]) -> list[ChildExit]:
    """The children that have exited with a non-zero status (or were killed)."""
    return [ChildExit(name, proc.returncode) for name, proc in children.items()
            if proc.returncode not in (None, 0)]


SERVER_START_S = 180.0
"""How long a launcher waits for its server to answer ``info``: an engine in a process of its
own (BlueSky) takes 6-25 s to start, longer than a client's 10 s connect timeout."""


def wait_until_serving(server: subprocess.Popen, serving: Callable[[], bool],
                       timeout_s: float = SERVER_START_S) -> None:
    """Ask ``serving()`` (does the server answer ``info``?) until it says so; raise
    :class:`ChildFailedError` if the server exits first, ``TimeoutError`` after
    ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while True:
        if server.poll() is not None:
            raise ChildFailedError(f"{ChildExit('server', server.returncode)} before it served")
        if serving():
            return
        if time.monotonic() >= deadline:
            raise TimeoutError(f"the server did not answer within {timeout_s:g}s")
        time.sleep(POLL_S)
