"""A process whose shutdown hangs after a stop signal still exits (status 1, with a reason)."""

from __future__ import annotations

import signal
import subprocess
import sys

HUNG = """
import threading
from acs_bridge.lifecycle import stop_on_signals
stop = stop_on_signals(hard_exit_s=1.0)
print("ready", flush=True)
stop.wait()
threading.Event().wait()   # a shutdown that never ends
"""


def test_a_hung_shutdown_ends_hard_after_the_grace() -> None:
    proc = subprocess.Popen([sys.executable, "-c", HUNG], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=30) == 1
    assert "exiting hard" in proc.stderr.read()


def test_the_hard_exit_happens_even_when_stderr_is_gone() -> None:
    """A launcher that died took the read end of its children's stderr pipe with it: the
    message fails (broken pipe) and the process must exit all the same."""
    proc = subprocess.Popen([sys.executable, "-c", HUNG], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    proc.stderr.close()
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=30) == 1
