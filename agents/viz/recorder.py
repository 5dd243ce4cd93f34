"""The visualiser loop: frames off the feed, placed on the timeline, logged in batches.

Frames are taken off the ring without waiting and gathered into a batch for up to
``window_s`` (or until ``max_batch`` are waiting); the batch is then logged as columns. When
the ring is empty the loop sleeps ``poll_s`` on the stop event. So the cost per tick stays
small at any server rate (a fast server fills big batches, a slow one is logged within the
window), and a recording holds few, large chunks. If the visualiser still falls behind, the
ring drops the oldest frames; gaps are counted and noted in the event log. When it is idle
(caught up), at most every few seconds, it hands the C heap's free memory back to the system
(:mod:`launch.heap`), so a backlog's memory does not stay resident.

Every payload is checked against ``info`` before it is drawn (a malformed or misshapen one is
counted in ``VizStats.malformed`` and skipped). Frames of a new run (the server restarted)
never go on the old run's timeline: the recorder closes the segment it was logging and asks
``new_segment(run)`` for the logger of a new one (the command line opens a new recording);
without ``new_segment`` they are skipped (``VizStats.other_runs``).

A long recording is cut into parts: once ``part_frames`` frames went to one logger, the
recorder closes it and asks ``new_part()`` for the next one, which gets the static scene and
the current layout again and goes on along the same timeline (the command line writes each
part as a file of its own, with its footer, so the footer's index never covers more than a
part; see ``acs-viz``).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from itertools import groupby
from typing import Protocol

from acs_bridge.events import EventKind
from acs_bridge.messages import Frame, RemoteInfo
from acs_bridge.schema import ProtocolError
from acs_bridge.validate import read_frame
from agents.viz.batch import TickPlacer, build_batch
from agents.viz.logger import FrameLogger
from launch.heap import HeapRelease

log = logging.getLogger("acs.viz")

POLL_S = 0.01
"""Sleep between polls of an empty ring."""
MAX_BATCH = 512
"""Most frames logged in one batch."""
BATCH_BUDGET_BYTES = 32 << 20
"""Most bytes of frames (as on the wire) gathered into one batch: a K = 256 server's ~400 KB
frames make batches of at most ~80, where :data:`MAX_BATCH` of them, decoded, held ~200 MB
while a visualiser that had fallen behind caught up (the command line sets ``max_batch``
from the joined frame's size)."""
FINAL_DRAIN = 4096
"""Most frames still logged after a stop request (what the ring holds by default)."""
BATCH_WINDOW_S = 0.2
"""How long the first frame of a batch may wait for others (the live view's extra lag)."""


@dataclass
class VizStats:
    """What the visualiser did."""

    logged: int = 0
    """Frames logged."""
    dropped: int = 0
    """Frames the ring dropped (ticks missing between logged frames)."""
    malformed: int = 0
    """Payloads that were not valid frames."""
    batches: int = 0
    """Batches logged."""
    episodes: int = 0
    """``episode_end`` events of the chosen world logged."""
    last_tick: int | None = None
    """Timeline tick of the last frame logged."""
    segments: int = 1
    """Recording segments: one per run followed."""
    parts: int = 1
    """Loggers used in all (a segment is cut into parts of ``part_frames`` frames)."""
    other_runs: int = 0
    """Frames of a new run skipped for want of a new segment."""


class FrameSource(Protocol):
    """Where frames come from (a :class:`~agents.viz.feed.MonitorFeed`, or a test double)."""

    def latest(self) -> bytes | Frame:
        """The current frame, to join a running episode."""

    def poll(self, max_frames: int) -> list[bytes | Frame]:
        """Frames that arrived since the last poll, oldest first, without waiting."""


SegmentFactory = Callable[[str], "FrameLogger"]
"""``new_segment(run)``: the logger of a new recording segment for run ``run``."""
PartFactory = Callable[[], "FrameLogger"]
"""``new_part()``: the logger of the next part of the current segment."""


class Recorder:
    """Feeds frames of one world to a :class:`FrameLogger`."""

    def __init__(self, info: RemoteInfo, logger: FrameLogger, world: int = 0,
                 max_batch: int = MAX_BATCH, new_segment: SegmentFactory | None = None,
                 new_part: PartFactory | None = None, part_frames: int | None = None) -> None:
        if not 0 <= world < info.engine.n_worlds:
            raise ValueError(f"world {world} does not exist; the simulation has worlds "
                             f"0..{info.engine.n_worlds - 1}")
        self.info = info
        self.logger = logger
        self.world = world
        self.max_batch = max_batch
        self.placer = TickPlacer(info.engine.dt)
        self.stats = VizStats()
        self.new_segment = new_segment
        self.new_part = new_part
        self.part_frames = part_frames if new_part is not None else None
        """Frames a logger takes before the next part begins (None: never)."""
        self._in_part = 0
        self.run: str | None = None
        """The run being recorded (None before the first frame)."""
        self._started = False
        self._dropped_before = 0

    def decode(self, payloads: Iterable[bytes | Frame]) -> list[Frame]:
        """Frames from payloads (frames already checked pass as they are); malformed or
        misshapen ones are counted and skipped."""
        frames = []
        for payload in payloads:
            if isinstance(payload, Frame):
                frames.append(payload)
                continue
            try:
                frames.append(read_frame(payload, self.info.engine))
            except ProtocolError as exc:
                self.stats.malformed += 1
                if self.stats.malformed == 1 or self.stats.malformed % 1000 == 0:
                    log.warning("skipping a payload that is not a frame (%d so far): %s",
                                self.stats.malformed, exc)
        return frames

    def ingest(self, frames: Iterable[Frame]) -> None:
        """Place frames on the timeline and log the new ones, one batch per run."""
        for run, group in groupby(frames, key=lambda f: f.run):
            if self.run is None:
                self.run = run
            elif run != self.run and not self._new_segment(run):
                self.stats.other_runs += len(list(group))
                continue
            self._ingest_run(list(group))
        if not self._started:  # nothing placed yet: the static scene still goes first
            self.logger.start(self.info, self.world)
            self._started = True

    def _new_segment(self, run: str) -> bool:
        """Close the segment of the old run and start one for ``run`` (False: cannot)."""
        if self.new_segment is None:
            log.warning("frames of a new run %s (was %s) are skipped: this recording holds one "
                        "run", run, self.run)
            return False
        self.close()
        self._dropped_before = self.stats.dropped
        self.logger = self.new_segment(run)
        self.run, self.placer, self._started = run, TickPlacer(self.info.engine.dt), False
        self.stats.segments += 1
        self.stats.parts += 1
        self._in_part = 0
        return True

    def _next_part(self) -> None:
        """Close the current part and go on in a new one, on the same timeline."""
        self.close()
        assert self.new_part is not None
        self.logger = self.new_part()
        self._started = False   # the static scene and the layout again, in the new part
        self.stats.parts += 1
        self._in_part = 0

    def _ingest_run(self, frames: list[Frame]) -> None:
        """Place frames of one run on the timeline and log the new ones as one batch."""
        placed = []
        for frame in frames:
            where = self.placer.place(frame)
            if where is not None:
                placed.append((*where, frame))
        if placed and self.part_frames is not None and self._in_part >= self.part_frames:
            self._next_part()
        if not self._started:
            self.logger.start(self.info, self.world)
        if not placed:
            self._started = True
            return
        batch = build_batch(placed, self.world, need_layout=not self._started)
        self._started = True
        self.logger.log(batch)
        self._in_part += len(batch)
        s = self.stats
        s.logged += len(batch)
        s.batches += 1
        s.dropped = self._dropped_before + self.placer.dropped
        s.last_tick = int(batch.ticks[-1])
        s.episodes += sum(1 for _, e in batch.events
                          if e.get("kind") == EventKind.EPISODE_END
                          and e.get("world") == self.world)
        log.debug("logged ticks %d..%d (%d frames)", batch.ticks[0], batch.ticks[-1], len(batch))

    def close(self) -> None:
        """Flush the logger."""
        if not self._started:
            self.logger.start(self.info, self.world)
            self._started = True
        self.logger.close()


def join(recorder: Recorder, feed: FrameSource) -> int | None:
    """Log the server's latest frame (joining mid-episode); return its timeline tick."""
    recorder.ingest(recorder.decode([feed.latest()]))
    return recorder.stats.last_tick


def follow(recorder: Recorder, feed: FrameSource, stop: threading.Event,
           episodes: int | None = None, window_s: float = BATCH_WINDOW_S,
           poll_s: float = POLL_S, final_drain: int = FINAL_DRAIN,
           idle_timeout_s: float | None = None,
           heap: HeapRelease | None = None) -> VizStats:
    """Log frames until ``stop`` is set, ``episodes`` episodes of the world have ended, or
    (with ``idle_timeout_s``) no frame has arrived for that long.

    Frames are gathered for up to ``window_s`` after the first of a batch arrives (or until
    ``max_batch`` are waiting), then logged together. When stopped, the frames already
    received (at most ``final_drain``) are logged before returning, so a recording ends
    where the Ctrl-C came. When the ring is empty, ``heap`` (a new :class:`HeapRelease` if
    None) may hand freed memory back (see the module doc).
    """
    heap = HeapRelease() if heap is None else heap
    pending: list[bytes] = []
    first_at = last_at = time.monotonic()
    while not stop.is_set():
        if episodes is not None and recorder.stats.episodes >= episodes:
            break
        got = feed.poll(recorder.max_batch - len(pending))
        now = time.monotonic()
        if got:
            first_at = first_at if pending else now
            last_at = now
        elif idle_timeout_s is not None and now - last_at >= idle_timeout_s:
            log.info("no frame for %.0fs; stopping", idle_timeout_s)
            break
        pending.extend(got)
        if pending and (len(pending) >= recorder.max_batch or now - first_at >= window_s):
            recorder.ingest(recorder.decode(pending))
            pending = []
        elif not got:
            heap.maybe()
            stop.wait(poll_s)
    if stop.is_set():
        pending.extend(feed.poll(final_drain))
    for i in range(0, len(pending), recorder.max_batch):
        recorder.ingest(recorder.decode(pending[i:i + recorder.max_batch]))
    return recorder.stats
