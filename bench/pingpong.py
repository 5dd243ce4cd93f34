"""Bare Zenoh ping-pong between two processes: the transport baseline of the gateway.

The pong side (``python -m bench.pingpong --listen EP``) opens a router-mode session, like the
server; the ping side opens a client-mode session, like :class:`acs_bridge.client.Client`.
Payloads are opaque bytes whose first 8 are a sequence number; nothing is encoded. Both
publishers use BLOCK congestion control. Two receive patterns are measured:

- ``fifo`` (the bare baseline): Zenoh's own FIFO channel, the receiving thread blocks in
  ``recv()`` inside Zenoh;
- ``queue`` (the gateway's pattern in ``acs_bridge.host`` and ``acs_bridge.client``): the
  subscriber callback copies the payload onto the gateway's ``WakeQueue`` that the main thread
  waits on with a deadline.
"""

from __future__ import annotations

import queue
import threading
import time

import zenoh

from acs_bridge.session import open_client, open_router
from acs_bridge.wake_queue import WakeQueue
from acs_bridge.zenoh_config import ZenohOptions, add_zenoh_arguments, zenoh_options
from launch.cli import command_parser

PING_KEY = "acs-bench/ping"
"""Key the ping side publishes on."""
PONG_KEY = "acs-bench/pong"
"""Key the pong side echoes on."""
PATTERNS = ("fifo", "queue")
"""Receive patterns, see the module docstring."""
RETRY_S = 0.05
"""While routes are being set up, the first ping is re-sent this often."""
WAKE_SEQ = 2**64 - 1
"""Sequence number of the wake-up sample a stuck ``fifo`` ping side sends itself."""


def serve_pong(listen: str, pattern: str, options: ZenohOptions | None = None) -> None:
    """Echo every ping back on :data:`PONG_KEY`, forever (the parent terminates us)."""
    with open_router(listen=listen, zenoh_options=options) as session:
        pub = session.declare_publisher(PONG_KEY,
                                        congestion_control=zenoh.CongestionControl.BLOCK)
        if pattern == "fifo":
            sub = session.declare_subscriber(PING_KEY)
            while True:
                pub.put(sub.recv().payload.to_bytes())
        inbox: WakeQueue[bytes] = WakeQueue()
        session.declare_subscriber(PING_KEY, lambda s: inbox.put(s.payload.to_bytes()))
        while True:
            pub.put(inbox.get())


class Pinger:
    """The ping side: one client-mode session, one publisher, one subscriber."""

    def __init__(self, connect: str, size: int, pattern: str = "fifo",
                 timeout_s: float = 20.0, options: ZenohOptions | None = None) -> None:
        if size < 8:
            raise ValueError("ping payload must hold at least the 8-byte sequence number")
        if pattern not in PATTERNS:
            raise ValueError(f"pattern must be one of {PATTERNS}, not {pattern!r}")
        self.timeout_s = timeout_s
        self._pad = bytes(size - 8)
        self._seq = 0
        self._sent_at = 0.0
        self._closed = threading.Event()
        self.session = open_client(connect, zenoh_options=options)
        self._pub = self.session.declare_publisher(
            PING_KEY, congestion_control=zenoh.CongestionControl.BLOCK)
        self._inbox: WakeQueue[bytes] = WakeQueue()
        self._fifo = pattern == "fifo"
        if self._fifo:
            self._sub = self.session.declare_subscriber(PONG_KEY)
            self._next = self._next_fifo
            threading.Thread(target=self._watchdog, daemon=True).start()
        else:
            self._sub = self.session.declare_subscriber(
                PONG_KEY, lambda s: self._inbox.put(s.payload.to_bytes()))
            self._next = self._next_queued

    def connect(self) -> None:
        """Re-send ping 0 until its pong arrives (routes take a moment to be set up)."""
        deadline = time.monotonic() + self.timeout_s
        while time.monotonic() < deadline:
            self._pub.put(self._payload(0))
            time.sleep(RETRY_S)  # a back-off between retries, not a synchronisation
            if self._drain_for(0):
                self._seq = 1
                return
        raise TimeoutError(f"no pong within {self.timeout_s:g}s")

    def roundtrip(self) -> None:
        """One ping and its pong; raises ``TimeoutError`` after ``timeout_s``."""
        seq = self._seq
        self._seq += 1
        self._sent_at = time.monotonic()
        self._pub.put(self._payload(seq))
        while self._next() != seq:
            if time.monotonic() - self._sent_at > self.timeout_s:
                raise TimeoutError(f"no pong for ping {seq} within {self.timeout_s:g}s")
        self._sent_at = 0.0

    def _payload(self, seq: int) -> bytes:
        return seq.to_bytes(8, "little") + self._pad

    def _next_fifo(self) -> int:
        return int.from_bytes(self._sub.recv().payload.to_bytes()[:8], "little")

    def _next_queued(self) -> int:
        try:
            return int.from_bytes(self._inbox.get(timeout=self.timeout_s)[:8], "little")
        except queue.Empty:
            return -1

    def _poll(self) -> bytes | None:
        """The next pong already received, or None; never blocks."""
        if self._fifo:
            sample = self._sub.try_recv()
            return None if sample is None else sample.payload.to_bytes()
        try:
            return self._inbox.get_nowait()
        except queue.Empty:
            return None

    def _drain_for(self, seq: int) -> bool:
        """Take every pong that arrived so far; whether one of them was ``seq``."""
        seen = False
        while (payload := self._poll()) is not None:
            seen = seen or int.from_bytes(payload[:8], "little") == seq
        return seen

    def _watchdog(self) -> None:
        """Unblock a ``fifo`` ``recv()`` whose pong is overdue by sending ourselves a sample."""
        while not self._closed.wait(1.0):
            sent = self._sent_at
            if sent and time.monotonic() - sent > self.timeout_s:
                self.session.put(PONG_KEY, WAKE_SEQ.to_bytes(8, "little"))

    def close(self) -> None:
        """Stop the watchdog, undeclare and close the session."""
        self._closed.set()
        self._sub.undeclare()
        self._pub.undeclare()
        self.session.close()


def main(argv: list[str] | None = None) -> int:
    """Entry point of the pong process."""
    p = command_parser("python -m bench.pingpong", __doc__)
    p.add_argument("--listen", required=True, help="Zenoh endpoint to listen on, tcp/HOST:PORT")
    p.add_argument("--pattern", choices=PATTERNS, default="fifo", help="receive pattern")
    add_zenoh_arguments(p)
    args = p.parse_args(argv)
    serve_pong(args.listen, args.pattern, zenoh_options(args))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
