"""Launchers wait for their server to answer before starting its clients (slow engines)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from launch.watch import ChildFailedError, wait_until_serving


def test_returns_once_the_health_check_passes() -> None:
    server = subprocess.Popen([sys.executable, "-c", "import signal; signal.pause()"])
    try:
        wait_until_serving(server, lambda: True, timeout_s=5)
    finally:
        server.kill()
        server.wait()


def test_a_server_that_exits_first_is_named() -> None:
    server = subprocess.Popen([sys.executable, "-c", "raise SystemExit(3)"])
    with pytest.raises(ChildFailedError, match="server exited with status 3"):
        wait_until_serving(server, lambda: False, timeout_s=30)


def test_a_server_that_never_answers_times_out() -> None:
    server = subprocess.Popen([sys.executable, "-c", "import signal; signal.pause()"])
    try:
        with pytest.raises(TimeoutError, match="did not answer within 1s"):
            wait_until_serving(server, lambda: False, timeout_s=1)
    finally:
        server.kill()
        server.wait()
