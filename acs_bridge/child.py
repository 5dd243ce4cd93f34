"""Start a child process that dies with its parent (every layer's one way to spawn).

:func:`start` is ``subprocess.Popen`` with unbuffered Python output and, on Linux, a
parent-death signal: the child gets SIGTERM when the process that started it dies, even by
SIGKILL, so a killed launcher or server leaves no orphan behind. ``launch.procs`` builds its
waiting and stopping on it; ``sim_server`` uses it for an engine's own process (BlueSky).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import subprocess
import sys
from collections.abc import Sequence
from typing import Any

_PR_SET_PDEATHSIG = 1   # linux/prctl.h


def _die_with_parent() -> None:
    """In the child, before exec: ask the kernel for SIGTERM when the parent dies."""
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)


def start(argv: Sequence[str], **popen: Any) -> subprocess.Popen:
    """Start ``argv`` (keyword arguments as for ``Popen``) with ``PYTHONUNBUFFERED=1`` in its
    environment; the child is sent SIGTERM if this process dies (Linux)."""
    env = dict(popen.pop("env", None) or os.environ, PYTHONUNBUFFERED="1")
    hook = _die_with_parent if sys.platform.startswith("linux") else None
    return subprocess.Popen(list(argv), env=env, preexec_fn=hook, **popen)
