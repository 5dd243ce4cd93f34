"""The client: connect to a gateway server over Zenoh, read ``info``, reset and step in lockstep.

    with Client(sim="default") as client:
        frame = client.reset(seed=1)
        while not (frame.state.terminated | frame.state.truncated).all():
            frame = client.step(velocity, direction)

Frames arrive on a subscriber whose callback only queues bytes; decoding happens in the
caller's thread. Every wait has a deadline and raises :class:`GatewayTimeoutError` when it passes.

What the client receives is checked before anything uses it (:mod:`acs_bridge.validate`):
a payload that is not a frame of this simulation's current run, with the dtypes and shapes
its ``info`` implies, is counted in :attr:`Client.rejected` (by reason), logged at a bounded
rate and skipped; so are junk replies and errors.

**Runs.** The client follows the server's liveliness token (:mod:`acs_bridge.presence`). When
a new run comes up (the server restarted), it reads ``info`` again, refuses a run whose
engine facts differ (:class:`IncompatibleRunError`), and goes on: a commanding client's next
frame is the new run's current frame (so an agent answers it, and a lockstep server waiting
at frame 0 never deadlocks); an observer follows the new run from its ``seq`` 0.
:attr:`Client.run` is the current run id, :attr:`Client.runs` every run followed.

**Observers** (``observer=True``: evaluator, trainer, visualiser) follow the lossy ``monitor``
key into a bounded inbox, so they can never hold the simulation back, and get every frame
in order anyway: gaps are refilled from the server's ``history`` (:mod:`acs_bridge.observer`),
and what could not be recovered is reported exactly (:attr:`Client.lost`).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence

import numpy as np
import zenoh

from acs_bridge import keys
from acs_bridge.assignment import own_columns
from acs_bridge.error_inbox import drain_errors
from acs_bridge.errors import (
    GatewayError,
    GatewayTimeoutError,
    IncompatibleRunError,
    NewRunError,
)
from acs_bridge.feeds import Feed, FrameFeed, MonitorFeed
from acs_bridge.following import REFILL_TIMEOUT_S, RunFollower
from acs_bridge.frame_check import FrameChecker
from acs_bridge.inbox import Inbox
from acs_bridge.messages import (
    Command,
    Frame,
    RemoteInfo,
    info_from_message,
    reset_request,
)
from acs_bridge.observer import GapFiller, LostRange, Refill
from acs_bridge.presence import Presence
from acs_bridge.query import ask, ask_once
from acs_bridge.refill import fetch_history
from acs_bridge.rejects import Rejections
from acs_bridge.session import open_client
from acs_bridge.wake_queue import WakeQueue
from acs_bridge.zenoh_config import ZenohOptions

__all__ = ["Client", "GatewayError", "GatewayTimeoutError", "IncompatibleRunError",
           "NewRunError"]

log = logging.getLogger("acs.client")

SLICE_S = 0.05
"""Longest single wait inside a longer one (so run changes and errors are seen quickly)."""
DEFAULT_INBOX_FRAMES = 4096
"""Frames an observer's inbox holds before dropping the oldest."""
DEFAULT_INBOX_BYTES = 256 * 2**20
"""Bytes an observer's inbox holds before dropping the oldest."""


NOTICE_CODES = frozenset({"engine_failed", "duplicate_agent"})
"""Error codes that report something to an agent rather than refuse one of its commands:
they never count as a refusal (:meth:`Client._raise_own_errors`, acs-agent's watch)."""
RESTART_CODES = frozenset({"future_tick", "stale_tick"})
"""Refusal codes a restarted server gives a command of the old run's ticks."""


class Client:
    """A lockstep client of one simulation; commands every UAV unless told otherwise.

    ``commands=False`` opens a listen-only client (trainer, evaluator): it follows frames and
    queries, and declares no command publisher. ``observer=True`` (listen-only) follows the
    ``monitor`` key with gap refill (see the module doc), from the run's start
    (``join="start"``) or from the server's latest frame (``join="latest"``).
    ``zenoh_options`` adds a Zenoh config file and overrides to the session it opens
    (:mod:`acs_bridge.zenoh_config`).

    It owns three parts, each with its own state: a :class:`~acs_bridge.following.RunFollower`
    (which run, its ``info``), a :class:`~acs_bridge.frame_check.FrameChecker` (is a payload
    a frame of that run) and a feed (:mod:`acs_bridge.feeds`: the next frame); the client
    ties them together when a new run comes up (:meth:`_follow`).
    """

    def __init__(self, sim: str = "default", connect: str | list[str] | None = None,
                 agent: str = "client", timeout_s: float = 10.0,
                 session: zenoh.Session | None = None, commands: bool = True,
                 zenoh_options: ZenohOptions | None = None, observer: bool = False,
                 join: str = "start", inbox_frames: int = DEFAULT_INBOX_FRAMES,
                 inbox_bytes: int = DEFAULT_INBOX_BYTES) -> None:
        if observer and commands:
            raise ValueError("an observer sends no commands: pass commands=False")
        if join not in ("start", "latest"):
            raise ValueError(f"join must be 'start' or 'latest', not {join!r}")
        self.sim = keys.check_id(sim)
        self.agent = keys.check_id(agent, "agent id")
        self.timeout_s = timeout_s
        self.observer = observer
        self.rejected = Rejections(log, f"message on acs/{sim}")
        """Messages skipped, by reason (``rejected.counts``)."""
        self._own_session = session is None
        self._closed = False
        self.session = session or open_client(connect, timeout_s, zenoh_options)
        self._subscribers: list[zenoh.Subscriber] = []
        self.presence: Presence | None = None
        self._commands: zenoh.Publisher | None = None
        """Command publisher; ``None`` for a listen-only client (``commands=False``)."""
        try:   # no server, a foreign info...: what was declared goes with the error
            self._start(commands, join, Inbox(inbox_frames, inbox_bytes) if observer
                        else Inbox())
        except BaseException:
            self.close()
            raise

    def _start(self, commands: bool, join: str, inbox: Inbox) -> None:
        """Declare the subscribers and the publisher, read ``info``, set up the feed."""
        self._errors: WakeQueue[bytes] = WakeQueue()
        self._subscribers = self._subscribe(inbox)
        self.presence = Presence(self.session, self.sim)
        if commands:
            self._commands = self.session.declare_publisher(
                keys.command(self.sim, self.agent),
                congestion_control=zenoh.CongestionControl.BLOCK)
        self._runs = RunFollower(self.session, self.sim, self.presence, self.rejected,
                                 ask(self.session, keys.info(self.sim), info_from_message,
                                     self.rejected, self.timeout_s))
        self._check = FrameChecker(self.sim, self.rejected, lambda: self._runs.info)
        self.latest: Frame | None = None
        self._history_sn = 0
        self._command_sn = 0
        self._filler = (GapFiller(self.run, self._fetch_history, from_start=join == "start")
                        if self.observer else None)
        self._feed: Feed = (FrameFeed(inbox, self._check, self._latest_once)
                            if self._filler is None else MonitorFeed(inbox, self._check,
                                                                     self._filler))
        if self._filler is not None and join == "latest":
            self._filler.place(self.fetch_latest())

    def _subscribe(self, inbox: Inbox) -> list[zenoh.Subscriber]:
        """Frames into ``inbox`` (``monitor`` for an observer, ``frame`` otherwise) and, when
        commanding or listening losslessly, errors."""
        if self.observer:  # nothing BLOCK: a stalled observer must not hold the server
            return [self.session.declare_subscriber(keys.monitor(self.sim), inbox.on_sample)]
        return [self.session.declare_subscriber(keys.frame(self.sim), inbox.on_sample),
                self.session.declare_subscriber(
                    keys.error(self.sim), lambda s: self._errors.put(s.payload.to_bytes()))]

    # -- what the client knows -------------------------------------------------------------

    @property
    def info(self) -> RemoteInfo:
        """The ``info`` of the run being followed."""
        return self._runs.info

    @property
    def run(self) -> str:
        """The id of the run being followed (``info.run``)."""
        return self._runs.run

    @property
    def runs(self) -> list[str]:
        """Every run followed, oldest first."""
        return self._runs.runs

    @property
    def server_alive(self) -> bool:
        """False from the moment the current run's token goes until a run comes up."""
        return self._runs.server_alive

    @property
    def frames_received(self) -> int:
        """Frame payloads received (before any check)."""
        return self._feed.inbox.received

    @property
    def lost(self) -> list[LostRange]:
        """Observer: the (newest) ranges of frames that could not be recovered."""
        return list(self._filler.lost) if self._filler is not None else []

    @property
    def lost_frames(self) -> int:
        """Observer: frames that could not be recovered, in all (0 for other clients)."""
        return self._filler.lost_frames if self._filler is not None else 0

    @property
    def before_join(self) -> int:
        """Observer: frames of the first run the server no longer held when it joined."""
        return self._filler.before_join if self._filler is not None else 0

    # -- following runs --------------------------------------------------------------------

    def _watch_runs(self) -> None:
        """Read liveliness changes; follow a new run that ``info`` confirms."""
        info = self._runs.watch()
        if info is not None:
            self._follow(info)

    def _check_run(self) -> None:
        """Ask ``info`` now whether a new run serves this simulation; follow it if so."""
        info = self._runs.check()
        if info is not None:
            self._follow(info)

    def _follow(self, info: RemoteInfo) -> None:
        """Follow run ``info.run``: the feed finishes the old run, then starts the new one."""
        stash = self._feed.end_run()
        self._runs.follow(info)
        self._feed.start_run(stash)

    def _fetch_history(self, start: int, stop: int | None) -> Refill | None:
        """The history ``start``..``stop`` of the current run (None: no answer for it)."""
        return fetch_history(self.session, self.sim, self.run, start, stop, self.rejected,
                             self._check.read, self._history_source)

    def _history_source(self) -> zenoh.SourceInfo:
        """Who asks the history: this client's frame subscriber (the server keeps one budget
        per asking session, :mod:`acs_bridge.history_service`)."""
        self._history_sn += 1
        return zenoh.SourceInfo(self._subscribers[0].id, self._history_sn)

    def _latest_once(self) -> Frame | None:
        """The server's latest frame from one ``latest`` query (None: no answer)."""
        try:
            return ask_once(self.session, keys.latest(self.sim), self._check.reply,
                            self.rejected, REFILL_TIMEOUT_S)
        except GatewayError:
            return None

    # -- queries ---------------------------------------------------------------------------

    def _query(self, key: str, payload: bytes | None) -> bytes:
        """The first reply's payload to a state-changing query on ``key`` (never sent twice)."""
        return ask(self.session, key, bytes, self.rejected, self.timeout_s, payload,
                   changes_state=True)

    def _query_frame(self, key: str, payload: bytes | None = None,
                     changes_state: bool = False) -> Frame:
        """A frame from a query, following a new run if the reply comes from one."""
        frame = ask(self.session, key, self._check.reply, self.rejected, self.timeout_s,
                    payload, changes_state)
        if frame.run != self.run:
            self._check_run()
        if frame.run != self.run:
            raise GatewayError("foreign_run", f"{key} answered for run {frame.run[:40]!r}, "
                               f"not {self.run}")
        return frame

    def fetch_latest(self) -> Frame:
        """Ask the server for its latest frame (for joining a running simulation)."""
        self.latest = self._query_frame(keys.latest(self.sim))
        self._feed.seen(self.latest)
        return self.latest

    def reset(self, seed: int | None = None) -> Frame:
        """Reset every world with ``seed`` and return frame 0."""
        self.latest = self._query_frame(keys.reset(self.sim), reset_request(seed), True)
        self._feed.reset(self.latest)  # every queued frame belongs to the previous episode
        return self.latest

    # -- stepping --------------------------------------------------------------------------

    def send(self, velocity: np.ndarray, direction: np.ndarray, tick: int | None = None,
             uavs: Sequence[str] | None = None) -> None:
        """Publish a command for ``tick`` (default: the latest frame's) without waiting;
        without ``uavs``, the columns of the UAVs this agent may command are sent."""
        if tick is None:
            if self.latest is None:
                raise RuntimeError("no frame yet: call reset() or fetch_latest() first")
            tick = self.latest.tick
        velocity, direction = np.asarray(velocity), np.asarray(direction)
        if uavs is None:  # every UAV this agent may command (acs-server --assign)
            velocity, direction, uavs = own_columns(self.info.assignment, self.agent,
                                                    self.info.engine.agents, velocity, direction)
        command = Command(agent=self.agent, tick=tick, uavs=tuple(uavs), velocity=velocity,
                          direction=direction)
        if self._commands is None:
            raise RuntimeError(f"client {self.agent!r} was opened listen-only "
                               "(commands=False): it cannot send commands")
        self._command_sn += 1
        self._commands.put(command.to_bytes(self.sim),
                           source_info=zenoh.SourceInfo(self._commands.id, self._command_sn))

    def step(self, velocity: np.ndarray, direction: np.ndarray,
             uavs: Sequence[str] | None = None) -> Frame:
        """Command (K, M) speeds and (K, M, 3) ENU directions for the latest tick; return the
        next frame. Raises :class:`GatewayError` if the server refuses the command."""
        tick = self.latest.tick if self.latest is not None else 0
        self.send(velocity, direction, tick=tick, uavs=uavs)
        return self.wait_frame(tick + 1)

    def wait_frame(self, tick: int) -> Frame:
        """Wait for the frame of ``tick``, skipping older ones; raise on our own refusals
        (:class:`GatewayError`) and on a new run (:class:`NewRunError`)."""
        run = self.run
        deadline = time.monotonic() + self.timeout_s
        while True:
            self._raise_own_errors(tick - 1)
            frame = self._poll(min(SLICE_S, max(0.0, deadline - time.monotonic())))
            if self.run != run:
                if frame is not None:
                    self._feed.put_back(frame)
                raise NewRunError(run, self.run, tick)
            if frame is not None and frame.tick >= tick:
                self.latest = frame
                return frame
            if frame is None and time.monotonic() >= deadline:
                raise GatewayTimeoutError(f"no frame for tick {tick} within "
                                          f"{self.timeout_s:g}s")

    def next_frame(self, timeout_s: float | None = None) -> Frame | None:
        """The next frame, or None if none arrives within ``timeout_s`` (default: the
        client's timeout)."""
        deadline = time.monotonic() + (self.timeout_s if timeout_s is None else timeout_s)
        while True:
            frame = self._poll(min(SLICE_S, max(0.0, deadline - time.monotonic())))
            if frame is not None:
                self.latest = frame
                return frame
            if time.monotonic() >= deadline:
                return None

    def poll_frames(self, max_frames: int) -> list[Frame]:
        """Up to ``max_frames`` frames that are ready, oldest first, without waiting for more."""
        out: list[Frame] = []
        while len(out) < max_frames and (frame := self.next_frame(0.0)) is not None:
            out.append(frame)
        return out

    def _poll(self, wait_s: float) -> Frame | None:
        """The next frame to hand over, waiting up to ``wait_s`` for one to arrive."""
        self._watch_runs()
        return self._feed.poll(wait_s)

    # -- errors ----------------------------------------------------------------------------

    def errors(self) -> list[dict]:
        """Every valid error message of this simulation received so far (for any agent),
        oldest first; junk is counted in :attr:`rejected` and skipped."""
        return drain_errors(self._errors, self.sim, self.rejected)

    def sent_by_us(self, error: dict) -> bool:
        """Whether a refusal on our key is of a command this client sent: its ``sender`` is
        our session (a server that names no sender: assumed ours). Another process publishing
        on our key gets refusals with its own sender, or none."""
        if "sender" not in error:
            return True
        return error["sender"] == str(self.session.zid())

    def _raise_own_errors(self, sent_tick: int) -> None:
        """Raise the refusal of our command for ``sent_tick``; refusals of commands for other
        ticks (sent before a restart) or sent by another process on our key are skipped."""
        for error in self.errors():
            if error["code"] == "engine_failed":   # the server exits: wait_frame sees it go
                log.error("%s: the server's engine failed: %s", self.sim, error["reason"])
            if error["code"] in NOTICE_CODES:
                continue
            if error.get("agent") != self.agent or not self.sent_by_us(error) or \
                    error.get("command_tick") not in (None, sent_tick):
                continue
            if error["code"] in RESTART_CODES and self._run_changed():
                return   # a new server refused a tick of the old run: wait_frame says so
            raise GatewayError(error["code"], error["reason"])

    def _run_changed(self) -> bool:
        """Ask ``info`` now (a refusal may outrun the new run's liveliness token); whether a
        new run was adopted."""
        run = self.run
        self._check_run()
        return self.run != run

    # -- lifetime --------------------------------------------------------------------------

    def close(self) -> None:
        """Undeclare subscribers and publisher; close the session if this client opened it.
        A second call does nothing (Zenoh refuses to undeclare twice). A client never closed
        is closed at exit (:mod:`acs_bridge.exit_close`), so it cannot keep Python alive."""
        if self._closed:
            return
        self._closed = True
        for sub in self._subscribers:
            sub.undeclare()
        if self.presence is not None:
            self.presence.close()
        if self._commands is not None:
            self._commands.undeclare()
        if self._own_session:
            self.session.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
