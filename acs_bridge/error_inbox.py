"""Error messages as a client receives them: decoded, checked, junk counted and skipped."""

from __future__ import annotations

import queue

from acs_bridge.messages import error_from_bytes
from acs_bridge.rejects import Rejections
from acs_bridge.schema import ProtocolError
from acs_bridge.wake_queue import WakeQueue


def drain_errors(inbox: WakeQueue[bytes], sim: str,
                 rejected: Rejections) -> list[dict]:
    """Every valid ``error`` message of simulation ``sim`` queued in ``inbox``, oldest first;
    malformed ones and those of other simulations are counted in ``rejected`` and skipped."""
    out = []
    while True:
        try:
            payload = inbox.get_nowait()
        except queue.Empty:
            return out
        try:
            error = error_from_bytes(payload)
        except ProtocolError as exc:
            rejected.reject(exc.code, f"error message: {exc.reason}")
            continue
        if error["sim"] != sim:
            rejected.reject("foreign_sim", "an error message of another simulation")
            continue
        out.append(error)
