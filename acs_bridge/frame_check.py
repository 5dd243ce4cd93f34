"""How a client checks the frames it receives: of its simulation, of its current run.

:class:`FrameChecking` is a mixin of :class:`~acs_bridge.client.Client` (and what
:class:`~acs_bridge.following.RunFollowing` calls): every payload goes through
:func:`~acs_bridge.validate.read_frame` against the current ``info``; what fails is counted
in ``rejected`` by reason and skipped.
"""

from __future__ import annotations

from acs_bridge.messages import Frame, RemoteInfo
from acs_bridge.rejects import Rejections
from acs_bridge.schema import ProtocolError
from acs_bridge.validate import read_frame


class FrameChecking:
    """Checked reading of frame payloads; the client provides ``sim``, ``run``, ``info``
    and ``rejected``."""

    sim: str
    run: str
    info: RemoteInfo
    rejected: Rejections

    def _decode(self, payload: bytes) -> Frame | None:
        """A checked frame of this simulation (any run), or None (counted as rejected)."""
        limits = self.info.limits
        try:
            frame = read_frame(payload, self.info.engine, limits.max_frame_bytes if limits
                               else 0)
        except ProtocolError as exc:
            self.rejected.reject(exc.code, exc.reason)
            return None
        if frame.sim != self.sim:
            self.rejected.reject("foreign_sim", f"a frame of simulation {frame.sim[:40]!r}")
            return None
        return frame

    def _read(self, payload: bytes) -> Frame | None:
        """A checked frame of the current run, or None (counted as rejected)."""
        frame = self._decode(payload)
        if frame is not None and frame.run != self.run:
            self.rejected.reject("foreign_run", f"a frame of run {frame.run[:40]!r}, not "
                                 f"{self.run}")
            return None
        return frame

    def _reply_frame(self, payload: bytes) -> Frame:
        """Parse a queried frame (``latest``, ``reset``); raises ProtocolError to skip it."""
        frame = self._decode(payload)
        if frame is None:
            raise ProtocolError("malformed", "not a frame of this simulation")
        return frame
