"""Asking the server's ``history`` for the frames an observer missed (docs/protocol.md, 8.1)."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

import zenoh

from acs_bridge import keys
from acs_bridge.errors import GatewayError
from acs_bridge.history import history_from_bytes
from acs_bridge.messages import Frame
from acs_bridge.observer import Refill
from acs_bridge.query import ask_once
from acs_bridge.rejects import Rejections

log = logging.getLogger("acs.client")

OPEN_RANGE_TIMEOUT_S = 0.5
"""Wait for a history query with no end (a peek at what follows the newest frame held)."""
RANGE_TIMEOUT_S = 5.0
"""Wait for a history query of a closed range: after a stall it may carry thousands of frames
(3 s at the ~800 ticks/s of the compiled engine), which a loaded server takes a while to
send; 2 s was once too short in CI."""


BUSY_RETRY_S = 0.1
"""Pause before asking again after a ``busy`` refusal (this client had too many waiting)."""


def fetch_history(session: zenoh.Session, sim: str, run: str, start: int, stop: int | None,
                  rejected: Rejections, read: Callable[[bytes], Frame | None],
                  source: Callable[[], zenoh.SourceInfo] | None = None) -> Refill | None:
    """The history ``start``..``stop`` of run ``run``, each payload read by ``read`` (None:
    no answer for this run). ``source()`` names the asking entity on each query, so the
    server budgets this client's queries apart from others'; a ``busy`` refusal is asked
    again until the query's wait is over."""
    selector = f"{keys.history(sim)}?from={start}" + ("" if stop is None else f";to={stop}")
    wait_s = RANGE_TIMEOUT_S if stop is not None else OPEN_RANGE_TIMEOUT_S
    deadline = time.monotonic() + wait_s
    while True:
        try:
            reply = ask_once(session, selector, history_from_bytes, rejected,
                             max(0.05, deadline - time.monotonic()),
                             source=None if source is None else source())
            break
        except GatewayError as exc:
            if exc.code == "busy" and time.monotonic() + BUSY_RETRY_S < deadline:
                time.sleep(BUSY_RETRY_S)
                continue
            log.warning("history query refused: %s", exc)
            return None
    if reply is None or reply.sim != sim or reply.run != run:
        return None
    return Refill([f for payload in reply.frames if (f := read(payload)) is not None], reply.next)
