"""Child processes, one way: start, wait for a line, stop (launchers, ``acs-up``, bench, tests).

- :func:`start` (:func:`acs_bridge.child.start`) is ``subprocess.Popen`` with unbuffered
  Python output and, on Linux, a parent-death signal: a child gets SIGTERM when the process
  that started it dies, even by SIGKILL, so a killed launcher leaves no orphan behind.
- :func:`module` is the command line of ``python -m MODULE ...`` with this interpreter.
- :func:`wait_for_line` reads a child's stdout until an awaited line (launchers wait on the
  line a child prints when it is ready), with a deadline.
- :class:`Child` collects one stream's lines on a thread, for callers that wait on several
  lines over time and must never block past a deadline (tests, benchmarks).
- :func:`stop` / :func:`stop_all` send SIGTERM (after SIGCONT, so a stopped child can act on
  it), wait, then SIGKILL; :func:`running` does the same at the end of a ``with`` block.
"""

from __future__ import annotations

import contextlib
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from acs_bridge.child import start
from acs_bridge.wake_queue import WakeQueue

STOP_GRACE_S = 10.0
"""How long a child gets to exit after SIGTERM before it is killed."""

LINE_DEADLINE_S = 30.0
"""Default deadline of :meth:`Child.wait_line`."""

def module(name: str, *args: str) -> list[str]:
    """Command line running ``python -m name args`` with this interpreter."""
    return [sys.executable, "-m", name, *args]


def _matcher(wanted: str | Callable[[str], bool]) -> Callable[[str], bool]:
    return wanted if callable(wanted) else (lambda text: text.strip() == wanted)


def _name(proc: subprocess.Popen) -> str:
    args = [str(a) for a in proc.args]
    return " ".join(args[1:3]) if len(args) > 2 and args[1] == "-m" else " ".join(args[:2])


def wait_for_line(proc: subprocess.Popen, wanted: str | Callable[[str], bool],
                  timeout_s: float) -> str:
    """Read ``proc``'s stdout until a line equals ``wanted`` (stripped) or satisfies it.

    Returns that line; raises ``RuntimeError`` if the process exits first and
    ``TimeoutError`` once the deadline has passed (checked after each line it prints).
    """
    matches = _matcher(wanted)
    deadline = time.monotonic() + timeout_s
    assert proc.stdout is not None
    while time.monotonic() < deadline:
        text = proc.stdout.readline()
        if not text and proc.poll() is not None:
            raise RuntimeError(f"{_name(proc)} exited with code {proc.returncode}")
        if matches(text):
            return text
    raise TimeoutError(f"{_name(proc)} did not print the awaited line within {timeout_s:g}s")


def check_alive(proc: subprocess.Popen, what: str) -> None:
    """Raise ``RuntimeError`` if a child process has already exited."""
    code = proc.poll()
    if code is not None:
        raise RuntimeError(f"{what} exited early with status {code}")


def stop_all(procs: Sequence[subprocess.Popen], timeout_s: float = STOP_GRACE_S) -> None:
    """SIGTERM every process still running (last started first), then kill the stubborn."""
    for proc in reversed(procs):
        if proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(proc.pid, signal.SIGCONT)
                proc.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + timeout_s
    for proc in procs:
        try:
            proc.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def stop(proc: subprocess.Popen, timeout_s: float = STOP_GRACE_S) -> None:
    """Stop one child as :func:`stop_all` does."""
    stop_all([proc], timeout_s)


@contextlib.contextmanager
def running(argv: Sequence[str], **popen: Any) -> Iterator[subprocess.Popen]:
    """Run ``argv`` (started by :func:`start`) for the duration of the block, then stop it."""
    proc = start(argv, **popen)
    try:
        yield proc
    finally:
        stop(proc)


class Child:
    """A started child whose ``stream`` ("stdout" or "stderr") lines a thread collects.

    The other stream is discarded unless ``other`` names a ``Popen`` target for it.
    """

    def __init__(self, argv: Sequence[str], stream: str = "stderr", other: Any = None,
                 **popen: Any) -> None:
        if stream not in ("stdout", "stderr"):
            raise ValueError(f"stream must be 'stdout' or 'stderr', not {stream!r}")
        other_name = "stderr" if stream == "stdout" else "stdout"
        popen.setdefault(other_name, subprocess.DEVNULL if other is None else other)
        self.popen = start(argv, **{stream: subprocess.PIPE}, text=True, **popen)
        self.lines: WakeQueue[str] = WakeQueue()
        self.seen: list[str] = []
        """Every line taken from the queue so far (for failure messages)."""
        self._reader = threading.Thread(target=self._read, args=(getattr(self.popen, stream),),
                                        daemon=True)
        self._reader.start()

    def _read(self, pipe: Any) -> None:
        for line in pipe:
            self.lines.put(line)

    def line(self, timeout_s: float) -> str | None:
        """The next line, or None if none comes within ``timeout_s``."""
        try:
            text = self.lines.get(timeout=timeout_s)
        except queue.Empty:
            return None
        self.seen.append(text)
        return text

    def wait_line(self, wanted: str | Callable[[str], bool],
                  timeout_s: float = LINE_DEADLINE_S) -> str:
        """The first line containing ``wanted`` (or satisfying it, if callable).

        Raises ``AssertionError`` naming the lines seen if the stream closes (the process is
        gone) or the deadline passes first.
        """
        matches = wanted if callable(wanted) else (lambda text: wanted in text)
        deadline = time.monotonic() + timeout_s
        while True:
            remaining = deadline - time.monotonic()
            text = self.line(max(0.0, min(0.2, remaining)))
            if text is None:
                assert self._reader.is_alive() or not self.lines.empty(), (
                    f"exited with {self.popen.poll()} before printing {wanted!r}: {self.seen}")
                assert remaining > 0, f"no {wanted!r} line within {timeout_s:g}s: {self.seen}"
                continue
            if matches(text):
                return text

    def stop(self, timeout_s: float = STOP_GRACE_S) -> None:
        """Stop the child (SIGCONT, SIGTERM, then SIGKILL after ``timeout_s``)."""
        stop(self.popen, timeout_s)

    def kill(self) -> None:
        """Make sure the process is gone, at once."""
        if self.popen.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.popen.pid, signal.SIGCONT)
            self.popen.kill()
        self.popen.wait()
