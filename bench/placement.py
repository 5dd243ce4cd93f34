"""Where a two-process measurement's server (child) and client (this process) run.

On this project's machine (2 virtual CPUs of a Firecracker VM) a wake-up across virtual
CPUs is expensive: the bare Zenoh ping-pong ran at about 13,000 round trips per second with
both processes on one CPU and about 3,000 with one CPU each, and when the scheduler places
them (``any``) it may do either, which is why unpinned figures jump between runs. Pinning
both ends the same way makes the figures of one run comparable with each other.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from dataclasses import dataclass

PLACEMENTS = ("any", "same", "split")
"""``any``: the scheduler decides; ``same``: both on the first usable CPU; ``split``: the
server on the first usable CPU, the client on the second."""


@dataclass(frozen=True)
class Placement:
    """The CPUs of each side (None: not pinned)."""

    server: frozenset[int] | None
    """CPUs of the child (server or pong side), which inherits them when started."""
    client: frozenset[int] | None
    """CPUs of this process (the measuring client) once the child runs."""

    def pin_server(self) -> None:
        """Pin this process to the server's CPUs: call just before starting the child."""
        if self.server is not None:
            os.sched_setaffinity(0, self.server)

    def pin_client(self) -> None:
        """Pin this process to the client's CPUs: call once the child has started."""
        if self.client is not None:
            os.sched_setaffinity(0, self.client)


@contextlib.contextmanager
def placed(name: str) -> Iterator[Placement]:
    """The :class:`Placement` called ``name`` (one of :data:`PLACEMENTS`); this process's
    CPU affinity is what it was before once the block ends."""
    if name not in PLACEMENTS:
        raise ValueError(f"placement must be one of {PLACEMENTS}, not {name!r}")
    original = os.sched_getaffinity(0)
    if name == "any":
        yield Placement(None, None)
        return
    cpus = sorted(original)
    if name == "split" and len(cpus) < 2:
        raise RuntimeError("placement 'split' needs two usable CPUs")
    server = frozenset(cpus[:1])
    client = server if name == "same" else frozenset(cpus[1:2])
    try:
        yield Placement(server, client)
    finally:
        os.sched_setaffinity(0, original)
