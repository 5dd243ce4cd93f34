"""A client of BlueSky's own network protocol (ZeroMQ + msgpack), without importing BlueSky.

BlueSky's server is a ZeroMQ forwarder: it binds an XPUB socket (``recv_port``: what clients
and sim nodes receive from) and an XSUB socket (``send_port``: what they send to). Every
message is two frames, ``[to_group.ljust(5, b"*") + topic + sender_id, msgpack(data)]``; ids
are 5 bytes (group byte, 3 random bytes, sequence byte ``chr(128 + index)``), a client's group
is ``b"C"``, a sim node's ``b"S"``. A node registers by subscribing to its own id; the server
forwards that subscription to every publisher, so a client's XPUB socket sees
``b"\\x01" + node_id`` when a node comes up and ``b"\\x00" + node_id`` when it goes (also when
its process dies: ZeroMQ drops the dead peer's subscriptions).

:class:`BlueskyLink` is the few calls the ``bluesky`` engine needs: wait for a sim node, send
it an ``ACSSTEP`` (our plugin, :mod:`sim_server.engines.bluesky_plugin`) and wait for the
``ACSSTATE`` answer, collecting the ``ECHO`` messages (stack command results) on the way.
It never blocks past a deadline and says what went wrong: :class:`BlueskyError`.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from typing import Any

try:
    import msgpack
    import zmq
except ImportError as exc:  # both come with BlueSky
    raise ImportError(f"the bluesky engine needs BlueSky and its {exc.name}: pip install "
                      "'bluesky-simulator==1.1.1' (the gateway's [bluesky] extra)") from exc

SERVER_ENV = "ACS_BLUESKY_SERVER"
"""``host:recv_port:send_port`` of a running BlueSky server for the bluesky engine to use
instead of starting one (its sim node must have our ACSLOCKSTEP plugin loaded)."""
SIM_DT_S = 1.0
"""BlueSky's integration step (``simdt``) the engine asks for, seconds."""

IDLEN = 5
GROUP_CLIENT, GROUP_SIM = b"C", b"S"
ECHO_ERROR_FLAGS = 1 | 2 | 4
"""BlueSky's ``BS_ARGERR | BS_FUNERR | BS_CMDERR``: an ECHO with one of them is a failed command."""


class BlueskyError(RuntimeError):
    """BlueSky failed, hung, refused a command or is not there; the message says which."""


def client_id() -> bytes:
    """A fresh client id: ``C``, three random bytes (no ``*``, BlueSky's padding), index 1."""
    return GROUP_CLIENT + os.urandom(IDLEN - 2).replace(b"*", b"_") + bytes([129])


class BlueskyLink:
    """A connection to a BlueSky server at ``host`` (its ``recv_port`` and ``send_port``).

    ``alive`` is called while waiting; it raises :class:`BlueskyError` when the BlueSky process
    is known to be gone (the launcher's check), so a dead process is reported at once rather
    than after the timeout.
    """

    def __init__(self, host: str, recv_port: int, send_port: int,
                 alive: Callable[[], None] = lambda: None) -> None:
        self.ctx = zmq.Context()
        self.sub = self.ctx.socket(zmq.SUB)
        self.pub = self.ctx.socket(zmq.XPUB)
        for sock in (self.sub, self.pub):
            sock.setsockopt(zmq.LINGER, 0)
        self.id = client_id()
        self.sub.connect(f"tcp://{host}:{recv_port}")
        self.pub.connect(f"tcp://{host}:{send_port}")
        self.sub.setsockopt(zmq.SUBSCRIBE, self.id)  # registers this client with the server
        self.poller = zmq.Poller()
        self.poller.register(self.sub, zmq.POLLIN)
        self.poller.register(self.pub, zmq.POLLIN)
        self.alive = alive
        self.where = f"{host}:{recv_port}/{send_port}"
        self.nodes: list[bytes] = []
        """Sim nodes seen registered (oldest first), still up."""
        self.node: bytes | None = None
        """The node this link steps."""
        self.gone: bytes | None = None
        """The node we step, once it has unregistered (died or quit)."""
        self.echoes: list[tuple[str, int]] = []
        """ECHO (text, flags) received since the last :meth:`request`."""
        self._seq = 0

    def close(self) -> None:
        """Close the sockets (the BlueSky process is the launcher's to stop)."""
        self.sub.close(0)
        self.pub.close(0)
        self.ctx.term()

    # -- receiving -------------------------------------------------------------------------

    def _poll(self, timeout_s: float) -> dict | None:
        """Handle what arrives within ``timeout_s``; return an ACSSTATE payload if one came."""
        for sock, _ in self.poller.poll(max(0, int(timeout_s * 1000))):
            if sock is self.pub:  # (un)subscriptions forwarded by the server
                frame = self.pub.recv()
                if len(frame) == IDLEN + 1 and frame[1:2] == GROUP_SIM and frame[-1] > 128:
                    node = frame[1:]
                    if frame[0] == 1 and node not in self.nodes:
                        self.nodes.append(node)
                    elif frame[0] == 0 and node in self.nodes:
                        self.nodes.remove(node)
                        if node == self.node:
                            self.gone = node
                continue
            head, *rest = self.sub.recv_multipart()
            topic = head[IDLEN:-IDLEN]
            data = msgpack.unpackb(rest[0], raw=False) if rest else None
            if topic == b"ECHO" and isinstance(data, dict):
                self.echoes.append((str(data.get("text", "")), int(data.get("flags", 0))))
            elif topic == b"ACSSTATE" and isinstance(data, dict):
                return data
        return None

    def wait_for_node(self, timeout_s: float) -> bytes:
        """The first sim node to register within ``timeout_s``; it becomes :attr:`node`."""
        deadline = time.monotonic() + timeout_s
        while not self.nodes:
            self.alive()
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise BlueskyError(f"no BlueSky sim node came up at {self.where} within "
                                   f"{timeout_s:g} s")
            self._poll(min(0.2, remaining))
        self.node = self.nodes[0]
        return self.node

    # -- requests --------------------------------------------------------------------------

    def send(self, topic: bytes, data: Any) -> None:
        """Send ``data`` on ``topic`` to the node."""
        assert self.node is not None, "no sim node selected (wait_for_node)"
        self.pub.send_multipart([self.node.ljust(IDLEN, b"*") + topic + self.id,
                                 msgpack.packb(data, use_bin_type=True)])

    def request(self, commands: list[str], advance: float, after: list[str],
                timeout_s: float) -> dict:
        """One ``ACSSTEP``: stack ``commands``, advance ``advance`` s, stack ``after``; return
        the node's ``ACSSTATE``. Raises :class:`BlueskyError` if the node is gone, answers
        nothing within ``timeout_s``, or echoes an error for a command."""
        self._seq += 1
        self.echoes = []
        self.send(b"ACSSTEP", {"seq": self._seq, "commands": commands, "advance": advance,
                               "after": after})
        deadline = time.monotonic() + timeout_s
        while True:
            if self.gone is not None:
                raise BlueskyError(f"the BlueSky sim node at {self.where} went away (its "
                                   "process died or quit) while stepping")
            self.alive()
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise BlueskyError(f"BlueSky at {self.where} did not answer step request "
                                   f"{self._seq} within {timeout_s:g} s (hung, or the "
                                   "ACSLOCKSTEP plugin is not loaded)")
            state = self._poll(min(0.2, remaining))
            if state is not None and state.get("seq") == self._seq:
                errors = [text for text, flags in self.echoes if flags & ECHO_ERROR_FLAGS]
                if errors:
                    raise BlueskyError("BlueSky refused a command: " + " | ".join(errors))
                return state
