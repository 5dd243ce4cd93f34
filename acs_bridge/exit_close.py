"""Zenoh sessions left open are closed when the interpreter exits, so Python can exit.

zenoh-python runs every callback of a subscriber in a Python thread of its own that is not a
daemon: a session that nobody closes (a script without ``client.close()`` or ``with``, a
constructor that raised half way) keeps those threads, and Python's exit waits for them
forever. Every session :mod:`acs_bridge.session` opens is registered here with
:func:`close_at_exit`; when the main thread ends, the sessions still open are closed before
Python waits for its threads, which then end.

The hook is ``threading._register_atexit``, what :mod:`concurrent.futures` uses for the same
reason: the functions it registers run in the main thread after it ends and before the other
threads are joined (``atexit`` functions run only after that join, too late). A daemon thread
closing sessions instead was measured to abort the interpreter, torn down under Zenoh's
close.
"""

from __future__ import annotations

import threading

import zenoh

_open: list[zenoh.Session] = []
_registered = False
_lock = threading.Lock()


def close_at_exit(session: zenoh.Session) -> zenoh.Session:
    """Register ``session`` to be closed at exit if it is still open then; return it.

    Sessions already closed are forgotten on each call, so a process that opens and closes
    many holds only the open ones.
    """
    global _registered
    with _lock:
        _open[:] = [s for s in _open if not s.is_closed()]
        _open.append(session)
        if not _registered:
            try:
                threading._register_atexit(close_open_sessions)  # type: ignore[attr-defined]
            except RuntimeError:   # already shutting down: the caller closes it itself
                return session
            _registered = True
    return session


def close_open_sessions() -> int:
    """Close every registered session still open; how many were."""
    with _lock:
        sessions, _open[:] = list(_open), []
    still_open = [s for s in sessions if not s.is_closed()]
    for session in still_open:
        session.close()
    return len(still_open)
