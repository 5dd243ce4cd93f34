"""History queries are answered off the stepping loop, clients in turn within their byte
rates: a client flooding the history gets ``busy`` refusals and at most its rate, while the
lockstep simulation keeps stepping and another client's refills keep working; all through a
real server and real Zenoh sessions."""

from __future__ import annotations

import threading
import time

import msgpack
import numpy as np
import zenoh
from support import DEADLINE_S

from acs_bridge import keys
from acs_bridge.client import Client
from acs_bridge.history_service import ANONYMOUS, TokenBucket, client_of
from acs_bridge.refill import fetch_history
from acs_bridge.session import open_client, open_router

SIM = "hist"
CLIENT_MB_S = 2.0
QUERIES = 2


def test_a_token_bucket_lets_its_rate_through_and_goes_into_debt_for_one_send() -> None:
    bucket = TokenBucket(1000.0, now=0.0)
    assert bucket.wait_s(0.0) == 0.0
    bucket.charge(3000, 0.0)                    # one send is never cut: 2000 bytes of debt
    assert bucket.wait_s(0.0) == 2.0 and bucket.wait_s(1.5) == 0.5
    assert bucket.wait_s(2.5) == 0.0 and not bucket.full(2.5) and bucket.full(3.5)


class Flood:
    """A session asking the whole history over and over, ``QUERIES + 2`` queries at a time,
    without saying who it is (the anonymous budget); counts what it is sent and refused."""

    def __init__(self, connect: str) -> None:
        self.session = open_client(connect, 10.0)
        self.sent = self.busy = 0
        self.bytes = 0
        self.stop = threading.Event()
        self._threads = [threading.Thread(target=self._ask, daemon=True)
                         for _ in range(QUERIES + 2)]
        self.started = time.monotonic()
        for thread in self._threads:
            thread.start()

    def _ask(self) -> None:
        while not self.stop.is_set():
            for reply in self.session.get(keys.history(SIM), timeout=10.0):
                if reply.ok is not None:
                    self.sent += 1
                    self.bytes += len(reply.ok.payload)
                elif msgpack.unpackb(reply.err.payload.to_bytes()).get("code") == "busy":
                    self.busy += 1
            self.stop.wait(0.001)

    def close(self) -> float:
        """Stop asking; the seconds it flooded."""
        self.stop.set()
        for thread in self._threads:
            thread.join(DEADLINE_S)
        self.session.close()
        return time.monotonic() - self.started


def test_a_history_flood_is_refused_busy_and_held_to_its_rate_while_the_run_goes_on(
        endpoint: str, start_server) -> None:
    start_server(endpoint, "--scenario", "wargame", "--agents", "3", "--worlds", "4",
                 "--history-client-mb-s", str(CLIENT_MB_S), "--history-total-mb-s", "8",
                 "--history-client-queries", str(QUERIES), sim=SIM)
    velocity, direction = np.full((4, 3), 20.0), np.tile([1.0, 0.0, 0.0], (4, 3, 1))
    with Client(sim=SIM, connect=endpoint, agent="pilot") as pilot:
        pilot.fetch_latest()
        for _ in range(150):                     # history to flood with: ~150 frames
            pilot.step(velocity, direction)
        flood = Flood(endpoint)
        try:
            with Client(sim=SIM, connect=endpoint, agent="watcher", commands=False,
                        observer=True) as watcher:
                ticks_before = pilot.latest.tick
                for _ in range(100):             # the lockstep run goes on under the flood
                    pilot.step(velocity, direction)
                assert pilot.latest.tick == ticks_before + 100
                refill = fetch_history(watcher.session, SIM, watcher.run, 10, 20,
                                       watcher.rejected, watcher._check.read,
                                       watcher._history_source)
                assert refill is not None, "another client's refill went unanswered"
                assert [f.seq for f in refill.frames] == list(range(10, 21))
        finally:
            seconds = flood.close()
    assert flood.busy > 0, "no query beyond the client's waiting limit was refused"
    allowed = CLIENT_MB_S * 2**20 * (seconds + 1.0) + 4 * 2**20   # rate, 1 s saved, 1 reply
    assert 0 < flood.bytes <= allowed, (flood.bytes, allowed, seconds)


def test_a_query_names_its_client_by_the_session_that_says_it_sent_it(endpoint: str) -> None:
    seen: list[str] = []
    with open_router(endpoint) as server, open_client(endpoint, 10.0) as asker:
        def answer(query: zenoh.Query) -> None:
            seen.append(client_of(query))
            query.reply(query.key_expr, b"ok")
            query.drop()
        queryable = server.declare_queryable("t/who", answer)
        subscriber = asker.declare_subscriber("t/none", lambda sample: None)
        deadline = time.monotonic() + DEADLINE_S
        while len(seen) < 2 and time.monotonic() < deadline:
            seen.clear()
            list(asker.get("t/who", timeout=1.0))
            list(asker.get("t/who", timeout=1.0,
                           source_info=zenoh.SourceInfo(subscriber.id, 1)))
        queryable.undeclare()
        subscriber.undeclare()
    assert seen == [ANONYMOUS, str(asker.zid())]
