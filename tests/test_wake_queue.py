"""WakeQueue: a FIFO whose timed get ends on time even when a signal handler runs during it."""

from __future__ import annotations

import queue
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from acs_bridge.wake_queue import WakeQueue

ROOT = Path(__file__).resolve().parents[1]

SLOW_HANDLER = """
import os, signal, threading, time
from acs_bridge.wake_queue import WakeQueue
q = WakeQueue()
signal.signal(signal.SIGUSR1, lambda *_: time.sleep(0.1))  # outlasts the 50 ms wait
threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGUSR1)).start()
started, empties = time.monotonic(), 0
while time.monotonic() - started < 1.0:
    try:
        q.get(timeout=0.05)
    except Exception:
        empties += 1
print("done", empties, flush=True)
"""


def test_a_signal_handler_longer_than_the_wait_does_not_block_get_for_ever() -> None:
    """With ``queue.SimpleQueue`` (CPython 3.11) this loop never ends: the wait resumes with a
    negative remainder, taken as no timeout. It hung an orphaned ``acs-server``."""
    done = subprocess.run([sys.executable, "-c", SLOW_HANDLER], cwd=ROOT, capture_output=True,
                          text=True, timeout=20)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("done ") and int(done.stdout.split()[1]) > 5


def test_fifo_timeout_and_nowait() -> None:
    q: WakeQueue[int] = WakeQueue()
    for i in range(3):
        q.put(i)
    assert q.qsize() == 3 and not q.empty()
    assert [q.get(timeout=1), q.get_nowait(), q.get()] == [0, 1, 2]
    assert q.empty()
    started = time.monotonic()
    with pytest.raises(queue.Empty):
        q.get(timeout=0.1)
    assert time.monotonic() - started >= 0.1
    with pytest.raises(queue.Empty):
        q.get_nowait()
    with pytest.raises(queue.Empty):
        q.get(timeout=0)


def test_many_producers_lose_nothing_and_wake_a_waiting_consumer() -> None:
    q: WakeQueue[tuple[int, int]] = WakeQueue()
    per, producers = 20_000, 4

    def produce(p: int) -> None:
        for i in range(per):
            q.put((p, i))

    threads = [threading.Thread(target=produce, args=(p,)) for p in range(producers)]
    for t in threads:
        t.start()
    seen: dict[int, list[int]] = {p: [] for p in range(producers)}
    for _ in range(per * producers):
        p, i = q.get(timeout=10)
        seen[p].append(i)
    for t in threads:
        t.join()
    assert all(items == list(range(per)) for items in seen.values())   # FIFO per producer
    late = threading.Timer(0.2, q.put, ((9, 9),))
    late.start()
    assert q.get(timeout=5) == (9, 9)


def test_no_module_of_the_project_uses_simple_queue() -> None:
    offenders = [str(path.relative_to(ROOT)) for folder in ("acs_bridge", "agents", "sim_server",
                                                            "launch", "bench")
                 for path in (ROOT / folder).rglob("*.py")
                 if "SimpleQueue(" in path.read_text() and path.name != "wake_queue.py"]
    assert not offenders, f"use acs_bridge.wake_queue.WakeQueue instead in {offenders}"
