"""How a client checks the frames it receives: of its simulation, of the run it follows.

:class:`FrameChecker` puts every payload through :func:`~acs_bridge.validate.read_frame`
against the ``info`` of the run being followed (asked for on each call, so a new run is
checked against its own ``info``); what fails is counted in a
:class:`~acs_bridge.rejects.Rejections` by reason and skipped. ``read_frame`` is called by
this module's name for it, so a benchmark can point that name at another reader.
"""

from __future__ import annotations

from collections.abc import Callable

from acs_bridge.messages import Frame, RemoteInfo
from acs_bridge.rejects import Rejections
from acs_bridge.schema import ProtocolError
from acs_bridge.validate import read_frame


class FrameChecker:
    """Checked reading of one simulation's frame payloads; ``info`` gives the current run's
    ``info`` (dtypes, shapes and size caps to check against, run id)."""

    def __init__(self, sim: str, rejected: Rejections, info: Callable[[], RemoteInfo]) -> None:
        self.sim = sim
        self.rejected = rejected
        self._info = info

    @property
    def run(self) -> str:
        """The id of the run being followed."""
        return self._info().run

    def decode(self, payload: bytes) -> Frame | None:
        """A checked frame of this simulation (any run), or None (counted as rejected)."""
        info = self._info()
        limits = info.limits
        try:
            frame = read_frame(payload, info.engine, limits.max_frame_bytes if limits else 0)
        except ProtocolError as exc:
            self.rejected.reject(exc.code, exc.reason)
            return None
        if frame.sim != self.sim:
            self.rejected.reject("foreign_sim", f"a frame of simulation {frame.sim[:40]!r}")
            return None
        return frame

    def read(self, payload: bytes) -> Frame | None:
        """A checked frame of the current run, or None (counted as rejected)."""
        frame = self.decode(payload)
        run = self.run
        if frame is not None and frame.run != run:
            self.rejected.reject("foreign_run", f"a frame of run {frame.run[:40]!r}, not {run}")
            return None
        return frame

    def reply(self, payload: bytes) -> Frame:
        """Parse a queried frame (``latest``, ``reset``); raises ProtocolError to skip it."""
        frame = self.decode(payload)
        if frame is None:
            raise ProtocolError("malformed", "not a frame of this simulation")
        return frame
