"""Shared fixtures: free loopback endpoints and real server processes."""

from __future__ import annotations

import dataclasses
import subprocess
from collections.abc import Callable, Iterator

import pytest

from acs_bridge.client import Client
from acs_bridge.session import free_loopback_endpoint
from agents.viz.analytics import disable_rerun_analytics
from launch.procs import Child, start, stop_all
from launch.stack import RAW, Stack

disable_rerun_analytics()  # every test and every process it starts: analytics off

E2E_FIXTURES = frozenset({"endpoint", "start_server", "procs"})
"""A test using any of these (directly or through another fixture) talks to real processes."""


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark every test that starts a server or opens Zenoh sessions as ``e2e``; the others
    are the fast loop (``pytest -m "not e2e"``)."""
    for item in items:
        if E2E_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.e2e)


@pytest.fixture
def endpoint() -> str:
    """A fresh loopback endpoint for one test."""
    return free_loopback_endpoint()


@pytest.fixture
def start_server() -> Iterator[Callable[..., subprocess.Popen]]:
    """Start ``python -m apps.server`` with extra flags; waits until ``info`` answers.

    Usage: ``proc = start_server(endpoint, "--scenario", "wargame", sim="t1")``.
    Every server started is terminated (SIGTERM, then killed) at teardown.
    """
    procs: list[subprocess.Popen] = []

    def start_one(endpoint: str, *args: str, sim: str = "test",
                  timeout_s: float = 30.0) -> subprocess.Popen:
        spec = dataclasses.replace(RAW, log_level="WARNING", extra=args)
        proc = start(Stack(sim, endpoint=endpoint).server_command(spec))
        procs.append(proc)
        with Client(sim=sim, connect=endpoint, agent="probe", timeout_s=timeout_s):
            pass  # connecting reads info, so the server is up
        return proc

    yield start_one
    stop_all(procs)


@pytest.fixture
def procs() -> Iterator[list[Child]]:
    """Child processes of one test (``support.Proc``); all are killed at teardown."""
    started: list[Child] = []
    yield started
    for proc in started:
        proc.kill()


@pytest.fixture
def one_torch_thread() -> Iterator[None]:
    """Run the test on one torch thread (tiny networks: more threads only contend for the
    shared cores), restoring the count afterwards."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
