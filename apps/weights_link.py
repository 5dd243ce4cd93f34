"""Actor weights over Zenoh on ``acs/<sim>/weights``: the trainer's side and the agent's.

:class:`WeightsPublisher` (trainer) publishes each ``weights`` message with congestion control
BLOCK and keeps the latest, which its queryable on the same key answers, so an agent that
starts late (or missed a publication) gets the current weights by asking. Queries are queued
by the callback and answered from the trainer's loop (:meth:`WeightsPublisher.serve`).

:class:`WeightsFeed` (agent) subscribes to the key; its callback only queues bytes, and
:meth:`WeightsFeed.newest` decodes, between ticks, the newest message received. A message
that does not decode, or is of another simulation, is counted in ``WeightsFeed.rejected``
(by reason), logged at most once a second per reason, and skipped.
"""

from __future__ import annotations

import logging
import queue
import time

import zenoh

from acs_bridge import keys
from acs_bridge.messages import Weights, weights_from_bytes
from acs_bridge.rejects import Rejections
from acs_bridge.schema import ProtocolError
from acs_bridge.wake_queue import WakeQueue

log = logging.getLogger("acs.weights")


class WeightsPublisher:
    """Publishes ``weights`` messages and answers queries for the latest one."""

    def __init__(self, session: zenoh.Session, sim: str) -> None:
        self.key = keys.weights(sim)
        self._queries: WakeQueue[zenoh.Query] = WakeQueue()
        self._publisher = session.declare_publisher(
            self.key, congestion_control=zenoh.CongestionControl.BLOCK)
        self._queryable = session.declare_queryable(self.key, self._queries.put)
        self.latest: bytes | None = None

    def publish(self, payload: bytes) -> None:
        """Publish one encoded ``weights`` message and remember it for queries."""
        self.latest = payload
        self._publisher.put(payload)

    def serve(self) -> None:
        """Answer the queries queued so far with the latest message (none yet: no reply)."""
        while True:
            try:
                query = self._queries.get_nowait()
            except queue.Empty:
                return
            with query:
                if self.latest is not None:
                    query.reply(self.key, self.latest)

    def close(self) -> None:
        """Undeclare the publisher and queryable."""
        self._queryable.undeclare()
        self._publisher.undeclare()


class WeightsFeed:
    """Receives ``weights`` messages; decoding happens in the caller's thread."""

    def __init__(self, session: zenoh.Session, sim: str) -> None:
        self.session, self.key, self.sim = session, keys.weights(sim), sim
        self.rejected = Rejections(log, f"weights message on {self.key}")
        """Messages skipped, by reason."""
        self._inbox: WakeQueue[bytes] = WakeQueue()
        self._subscriber = session.declare_subscriber(
            self.key, lambda s: self._inbox.put(s.payload.to_bytes()))

    def newest(self, timeout_s: float = 0.0) -> Weights | None:
        """The newest valid message received since the last call, or None; with
        ``timeout_s`` > 0, waits that long for one when none is queued."""
        newest = None
        wait = timeout_s
        while True:
            try:
                payload = self._inbox.get(timeout=wait) if wait > 0 else self._inbox.get_nowait()
            except queue.Empty:
                return newest
            wait = 0.0
            weights = self._decode(payload)
            if weights is None:
                continue
            if newest is None or weights.version >= newest.version:
                newest = weights

    def fetch(self, timeout_s: float) -> Weights | None:
        """Ask the trainer for its latest weights, retrying until ``timeout_s``; or None."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for reply in self.session.get(self.key, timeout=1.0):
                if reply.ok is not None and (
                        weights := self._decode(reply.ok.payload.to_bytes())) is not None:
                    return weights
            pushed = self.newest()
            if pushed is not None:
                return pushed
            time.sleep(0.1)  # no trainer yet (or no weights yet): ask again
        return None

    def _decode(self, payload: bytes) -> Weights | None:
        """A valid ``weights`` message of this simulation, or None (counted as rejected)."""
        try:
            weights = weights_from_bytes(payload)
        except ProtocolError as exc:
            self.rejected.reject(exc.code, exc.reason)
            return None
        except Exception as exc:  # anything a hostile payload can make the decoder do
            self.rejected.reject("malformed", type(exc).__name__)
            return None
        if weights.sim != self.sim:
            self.rejected.reject("foreign_sim", f"weights of simulation {weights.sim[:40]!r}")
            return None
        return weights

    def close(self) -> None:
        """Undeclare the subscriber."""
        self._subscriber.undeclare()
