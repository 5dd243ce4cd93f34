"""The frame history: the last frames a server published, kept so observers can refill gaps.

Observers (evaluator, trainer, visualiser) follow the lossy ``monitor`` key, so a stalled
observer never holds the simulation back; frames it missed are asked for afterwards on the
``acs/<sim>/history`` queryable with the selector parameters ``from`` and ``to`` (``seq``
numbers, inclusive). The server keeps at most :attr:`HistoryConfig.frames` frames and
:attr:`HistoryConfig.bytes` bytes (both in ``info``); a reply holds at most
:attr:`HistoryConfig.reply_bytes` bytes of frames (at least one frame), and ``next`` says
where to ask again. docs/protocol.md, section 8.1.
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import asdict, dataclass
from typing import Any, NamedTuple

from acs_bridge.schema import ProtocolError, decode, encode, field, short_repr

DEFAULT_FRAMES = 16384
"""Frames a server keeps by default (``acs-server --history-frames``)."""
DEFAULT_BYTES = 64 * 2**20
"""Bytes of frames a server keeps by default (``acs-server --history-mb``)."""
DEFAULT_REPLY_BYTES = 4 * 2**20
"""Bytes of frames one history reply holds at most (it always holds at least one frame)."""
DEFAULT_CLIENT_BYTES_PER_S = 16 * 2**20
"""History bytes one client is sent a second at most (``acs-server --history-client-mb-s``)."""
DEFAULT_TOTAL_BYTES_PER_S = 32 * 2**20
"""History bytes all clients together are sent a second at most (``--history-total-mb-s``)."""
DEFAULT_CLIENT_QUERIES = 4
"""History queries of one client that may wait for their answer; more are refused ``busy``."""


@dataclass(frozen=True)
class HistoryConfig:
    """How much history a server keeps (the ``history`` map of ``info``)."""

    frames: int = DEFAULT_FRAMES
    """Most frames kept (0: no history)."""
    bytes: int = DEFAULT_BYTES
    """Most bytes of frames kept."""
    reply_bytes: int = DEFAULT_REPLY_BYTES
    """Most bytes of frames in one reply."""
    client_bytes_per_s: int = DEFAULT_CLIENT_BYTES_PER_S
    """Most bytes of replies one client is sent a second (:mod:`acs_bridge.history_service`)."""
    total_bytes_per_s: int = DEFAULT_TOTAL_BYTES_PER_S
    """Most bytes of replies all clients together are sent a second."""
    client_queries: int = DEFAULT_CLIENT_QUERIES
    """Most queries of one client waiting for their answer."""

    def __post_init__(self) -> None:
        if self.frames < 0 or self.bytes < 0 or self.reply_bytes < 1:
            raise ValueError("history frames and bytes must be >= 0, reply_bytes >= 1")
        if self.client_bytes_per_s < 1 or self.total_bytes_per_s < 1 or self.client_queries < 1:
            raise ValueError("history budgets (bytes a second, waiting queries) must be >= 1")

    def to_message(self) -> dict[str, int]:
        """The ``history`` map of ``info``."""
        return asdict(self)


class Window(NamedTuple):
    """What one history reply carries: the frames, where to ask next, and what is held."""

    frames: list[bytes]
    """Frame payloads, oldest first."""
    next: int | None
    """The ``seq`` to ask next when the reply was cut, else None."""
    first: int | None
    """Oldest ``seq`` held when the window was taken."""
    last: int | None
    """Newest ``seq`` held when the window was taken."""


class HistoryRing:
    """The newest published frames, by ``seq``, within a frame and a byte budget; the
    stepping loop adds while another thread reads windows (a lock guards both)."""

    def __init__(self, config: HistoryConfig) -> None:
        self.config = config
        self._frames: deque[tuple[int, bytes]] = deque()
        self._bytes = 0
        self._lock = threading.Lock()

    def add(self, seq: int, payload: bytes) -> None:
        """Keep frame ``seq`` (its wire bytes); forget the oldest beyond the budget."""
        cfg = self.config
        with self._lock:
            if cfg.frames == 0 or len(payload) > cfg.bytes:
                self._frames.clear()
                self._bytes = 0
                return
            self._frames.append((seq, payload))
            self._bytes += len(payload)
            while len(self._frames) > cfg.frames or self._bytes > cfg.bytes:
                self._bytes -= len(self._frames.popleft()[1])

    def window(self, start: int | None, stop: int | None) -> Window:
        """:meth:`select` and the held bounds, taken together (the frames are shared, not
        copied: encoding them happens outside the lock)."""
        with self._lock:
            return Window(*self._select(start, stop), self.first, self.last)

    @property
    def first(self) -> int | None:
        """Oldest ``seq`` held (None when empty)."""
        return self._frames[0][0] if self._frames else None

    @property
    def last(self) -> int | None:
        """Newest ``seq`` held (None when empty)."""
        return self._frames[-1][0] if self._frames else None

    def __len__(self) -> int:
        return len(self._frames)

    def select(self, start: int | None, stop: int | None) -> tuple[list[bytes], int | None]:
        """Frames with ``start <= seq <= stop`` (None: from the oldest, to the newest), at
        most ``reply_bytes`` of them (at least one); and the ``seq`` to ask next, or None."""
        with self._lock:
            return self._select(start, stop)

    def _select(self, start: int | None, stop: int | None) -> tuple[list[bytes], int | None]:
        if not self._frames:
            return [], None
        first = self._frames[0][0]
        begin = max(first, start if start is not None else first)
        end = stop if stop is not None else self._frames[-1][0]
        out: list[bytes] = []
        size = 0
        for index in range(begin - first, len(self._frames)):
            seq, payload = self._frames[index]
            if seq > end:
                break
            if out and size + len(payload) > self.config.reply_bytes:
                return out, seq
            out.append(payload)
            size += len(payload)
        return out, None


def parse_range(parameters: Any) -> tuple[int | None, int | None]:
    """``from`` and ``to`` of a history query's selector parameters (``bad_value`` if they
    are not integers >= 0)."""
    bounds = []
    for name in ("from", "to"):
        text = parameters.get(name) if parameters is not None else None
        if text is None or text == "":
            bounds.append(None)
            continue
        if not (isinstance(text, str) and text.isdigit() and len(text) <= 19):
            raise ProtocolError("bad_value", f"history parameter {name}={short_repr(text)} "
                                "must be an integer >= 0")
        bounds.append(int(text))
    return bounds[0], bounds[1]


def history_message(sim: str, run: str, window: Window) -> bytes:
    """Encode a ``history`` reply: the frames of ``window`` (wire bytes, oldest first) of run
    ``run``."""
    return encode("history", {"sim": sim, "run": run, "first": window.first,
                              "last": window.last, "next": window.next,
                              "frames": window.frames})


@dataclass(frozen=True)
class HistoryReply:
    """A decoded ``history`` message (frames still as wire bytes)."""

    sim: str
    """Simulation id."""
    run: str
    """Run the frames belong to."""
    first: int | None
    """Oldest ``seq`` the server holds (None: none)."""
    last: int | None
    """Newest ``seq`` the server holds."""
    next: int | None
    """Where to ask again when the reply was cut by ``reply_bytes`` (None: it was not)."""
    frames: list[bytes]
    """Frame payloads, oldest first."""


def history_from_bytes(payload: bytes) -> HistoryReply:
    """Decode a ``history`` message; raises :class:`ProtocolError` if it is malformed."""
    m = decode(payload, "history")
    frames = field(m, "frames", list)
    if not all(isinstance(f, bytes) for f in frames):
        raise ProtocolError("malformed", "history frames must be binary payloads")
    bounds = [m.get(name) for name in ("first", "last", "next")]
    if any(b is not None and (type(b) is not int or b < 0) for b in bounds):
        raise ProtocolError("malformed", "history first/last/next must be ints >= 0 or nil")
    return HistoryReply(sim=field(m, "sim", str), run=field(m, "run", str), first=bounds[0],
                        last=bounds[1], next=bounds[2], frames=frames)
