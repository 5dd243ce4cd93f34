"""Process lifetime: every long-running command stops cleanly on SIGINT and SIGTERM."""

from __future__ import annotations

import signal
import threading


def stop_on_signals(stop: threading.Event | None = None) -> threading.Event:
    """Return an event that SIGINT and SIGTERM set (a new one unless ``stop`` is given).

    The process's loop checks it and exits after flushing what it writes.
    """
    stop = stop or threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    return stop
