"""Process lifetime: every long-running command stops cleanly on SIGINT and SIGTERM.

A stop request that the process does not complete within :data:`HARD_EXIT_S` (a shutdown
hung, e.g. in a network close to a peer that died) ends it anyway with exit status 1 and a
message, so a launcher's child never outlives it for long.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading

HARD_EXIT_S = 30.0
"""Seconds a process has after a stop signal before it exits hard."""


def _exit_hard(seconds: float) -> None:
    """End the process now (stop requested ``seconds`` ago and it is still running).

    The message is best effort: a launcher that died takes the stderr pipe with it, and a
    failed write must not stop the exit (it once left an orphan running).
    """
    with contextlib.suppress(Exception):
        print(f"{os.path.basename(sys.argv[0])}: did not stop within {seconds:g}s of the "
              "stop signal; exiting hard", file=sys.stderr, flush=True)
    os._exit(1)


def stop_on_signals(stop: threading.Event | None = None,
                    hard_exit_s: float = HARD_EXIT_S) -> threading.Event:
    """Return an event that SIGINT and SIGTERM set (a new one unless ``stop`` is given).

    The process's loop checks it and exits after flushing what it writes; if it is still
    running ``hard_exit_s`` after the first signal, it exits hard (status 1).
    """
    stop = stop or threading.Event()

    def on_signal(*_: object) -> None:
        if not stop.is_set():
            timer = threading.Timer(hard_exit_s, _exit_hard, (hard_exit_s,))
            timer.daemon = True
            timer.start()
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    return stop
