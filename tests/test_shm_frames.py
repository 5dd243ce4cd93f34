"""Frames through shared memory (acs_bridge.shm_frames): byte-identical, with a plain fallback.

The end-to-end tests run a publisher in a child process (this file run as a script, a
router-mode session, as the server) and subscribe from this process (a client-mode session,
as a client). The child's sessions turn Zenoh's own implicit shared-memory copy off
(``transport_optimization``), so a frame that arrives in shared memory got there through
:class:`FramePublisher` and nothing else.
"""

from __future__ import annotations

import argparse
import json
import logging
import queue
import random
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace

import msgpack
import pytest
import zenoh

from acs_bridge import shm_frames
from acs_bridge.session import free_loopback_endpoint, open_client, open_router
from acs_bridge.shm_frames import (
    SHM_ENABLED_KEY,
    FramePublisher,
    ShmPool,
    came_through_shm,
    payload_bytes,
    shm_enabled_for,
)
from acs_bridge.zenoh_config import ZenohOptions, add_zenoh_arguments, zenoh_options
from launch.procs import Child

FRAME_KEY = "acs-test/shm/frame"
ASK_KEY = "acs-test/shm/ask"
LARGE = 1_550_000
"""A frame of 1024 worlds of 4 UAVs."""
SMALL = 2_500
"""A frame of one world."""
NO_IMPLICIT = ("transport/shared_memory/transport_optimization/enabled", "false")
SHM_OFF = (SHM_ENABLED_KEY, "false")
DEADLINE_S = 20.0
RETRY_S = 0.5


def frame(seq: int, size: int) -> bytes:
    """A msgpack message of about ``size`` bytes whose contents depend on ``seq``."""
    blob = random.Random(seq).randbytes(size)
    return msgpack.packb({"type": "frame", "seq": seq, "blob": blob})


# -- the child: publishes frame(seq, size) for every ask ------------------------------------

def serve(listen: str, options: ZenohOptions) -> None:
    with open_router(listen=listen, zenoh_options=options) as session:
        pub = FramePublisher(session.declare_publisher(
            FRAME_KEY, congestion_control=zenoh.CongestionControl.BLOCK),
            enabled=shm_enabled_for(options))
        asks = session.declare_subscriber(ASK_KEY)
        print("ready", flush=True)
        while True:
            seq, size = json.loads(asks.recv().payload.to_bytes())
            sent = pub.put(frame(seq, size))
            print(json.dumps({"seq": seq, "shm": isinstance(sent, zenoh.ZBytes)
                              and sent.as_shm() is not None}), flush=True)


def child_main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--listen", required=True)
    add_zenoh_arguments(p)
    args = p.parse_args()
    serve(args.listen, zenoh_options(args))


# -- the parent ------------------------------------------------------------------------------

class Subscriber:
    """A client-mode session asking the child for frames and keeping what arrives."""

    def __init__(self, endpoint: str, child: Child, overrides: tuple = ()) -> None:
        self.child = child
        self.session = open_client(endpoint, zenoh_options=ZenohOptions(overrides=overrides))
        self.got: queue.Queue[tuple[bool, bytes]] = queue.Queue()
        self.session.declare_subscriber(
            FRAME_KEY, lambda s: self.got.put((came_through_shm(s), payload_bytes(s))))
        self.seq = 0

    def ask(self, size: int) -> tuple[bool, bytes, bool]:
        """(arrived in SHM, payload, the child put it from SHM) of a fresh frame of ``size``.

        The ask is re-sent until its frame arrives: routes take a moment to be set up."""
        self.seq += 1
        deadline = time.monotonic() + DEADLINE_S
        while time.monotonic() < deadline:
            self.session.put(ASK_KEY, json.dumps([self.seq, size]))
            try:
                while True:
                    shm, payload = self.got.get(timeout=RETRY_S)
                    if msgpack.unpackb(payload)["seq"] == self.seq:
                        return shm, payload, self._child_used_shm()
            except queue.Empty:
                continue
        raise AssertionError(f"no frame {self.seq} within {DEADLINE_S:g}s")

    def _child_used_shm(self) -> bool:
        line = self.child.wait_line(lambda t: json.loads(t).get("seq") == self.seq
                                    if t.startswith("{") else False, DEADLINE_S)
        return json.loads(line)["shm"]

    def close(self) -> None:
        self.session.close()


def publisher(*overrides: tuple[str, str]) -> Iterator[tuple[str, Child]]:
    endpoint = free_loopback_endpoint()
    args = [a for key, value in overrides for a in ("--zenoh-cfg", f"{key}:{value}")]
    child = Child([sys.executable, str(Path(__file__).resolve()), "--listen", endpoint, *args],
                  stream="stdout")
    try:
        child.wait_line("ready", DEADLINE_S)
        yield endpoint, child
    finally:
        child.kill()


@pytest.fixture(scope="module")
def shm_publisher() -> Iterator[tuple[str, Child]]:
    """A child publishing with shared memory on (Zenoh's implicit copy off)."""
    yield from publisher(NO_IMPLICIT)


@pytest.fixture(scope="module")
def plain_publisher() -> Iterator[tuple[str, Child]]:
    """A child whose Zenoh config turns shared memory off."""
    yield from publisher(NO_IMPLICIT, SHM_OFF)


def subscriber(endpoint_child: tuple[str, Child], *overrides: tuple[str, str]
               ) -> Iterator[Subscriber]:
    sub = Subscriber(*endpoint_child, overrides=overrides)
    try:
        yield sub
    finally:
        sub.close()


@pytest.mark.e2e
def test_large_frames_arrive_byte_identical_through_shared_memory(shm_publisher) -> None:
    for sub in subscriber(shm_publisher):
        for _ in range(3):
            shm, payload, sent_shm = sub.ask(LARGE)
            assert sent_shm, "a large frame must be put from the shared-memory pool"
            assert shm, "a large frame between two processes on one host must arrive in SHM"
            assert payload == frame(sub.seq, LARGE)


@pytest.mark.e2e
def test_small_frames_take_the_plain_path_byte_identical(shm_publisher) -> None:
    for sub in subscriber(shm_publisher):
        shm, payload, sent_shm = sub.ask(SMALL)
        assert not sent_shm and not shm
        assert payload == frame(sub.seq, SMALL)


@pytest.mark.e2e
def test_a_peer_without_shared_memory_gets_the_same_bytes(shm_publisher) -> None:
    """A session with shared memory off stands for a peer on another host: Zenoh must hand
    it a plain copy of the buffer the publisher put from shared memory."""
    for sub in subscriber(shm_publisher, SHM_OFF):
        shm, payload, sent_shm = sub.ask(LARGE)
        assert sent_shm and not shm
        assert payload == frame(sub.seq, LARGE)


@pytest.mark.e2e
def test_shared_memory_off_in_config_publishes_plain_bytes(plain_publisher) -> None:
    for sub in subscriber(plain_publisher):
        shm, payload, sent_shm = sub.ask(LARGE)
        assert not sent_shm and not shm
        assert payload == frame(sub.seq, LARGE)


# -- in process --------------------------------------------------------------------------------

def test_the_pool_copies_large_payloads_and_passes_small_ones_through() -> None:
    pool = ShmPool(threshold=64 * 1024)
    small = frame(1, 100)
    assert pool.wrap(small) is small
    large = frame(2, 200_000)
    wrapped = pool.wrap(large)
    assert isinstance(wrapped, zenoh.ZBytes) and wrapped.as_shm() is not None
    assert wrapped.to_bytes() == large
    assert (pool.shared, pool.plain) == (1, 1)


def test_a_full_pool_falls_back_to_plain_bytes_and_says_so_once(caplog) -> None:
    pool = ShmPool(threshold=1, frames=1)
    payload = bytes(300_000)
    held = [pool.wrap(payload) for _ in range(4)]
    assert isinstance(held[0], zenoh.ZBytes)
    assert held[-1] is payload and pool.full >= 2
    assert len([r for r in caplog.records if "no room" in r.getMessage()]) == 1
    del held
    assert isinstance(pool.wrap(payload), zenoh.ZBytes), "freed buffers are reused"


def test_no_provider_means_plain_bytes_for_good(monkeypatch, caplog) -> None:
    def refuse(_layout: object) -> None:
        raise zenoh.ZError("no /dev/shm here")

    stub = SimpleNamespace(ShmProvider=SimpleNamespace(default_backend=refuse))
    monkeypatch.setattr(shm_frames, "shm", stub)
    pool = ShmPool(threshold=1)
    payload = bytes(1000)
    with caplog.at_level(logging.WARNING, logger="acs.shm"):
        assert pool.wrap(payload) is payload and pool.wrap(payload) is payload
    assert not pool.enabled and pool.plain == 2
    assert len(caplog.records) == 1


def test_disabled_pool_never_creates_a_segment() -> None:
    pool = ShmPool(threshold=1, enabled=False)
    payload = bytes(200_000)
    assert pool.wrap(payload) is payload
    assert pool.capacity == 0 and pool.shared == 0


def test_shm_enabled_follows_the_config() -> None:
    assert shm_enabled_for(None)
    assert not shm_enabled_for(ZenohOptions(overrides=(SHM_OFF,)))
    assert shm_enabled_for(ZenohOptions(overrides=((SHM_ENABLED_KEY, "true"),)))


if __name__ == "__main__":
    child_main()
