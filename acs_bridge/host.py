"""The host loop: serves any :class:`~acs_bridge.engine.Engine` over Zenoh.

Zenoh callbacks only put what arrives on one queue; a single thread takes it off, validates,
and steps the engine, so nothing blocks or calls Zenoh inside a callback and the world is
only ever touched by one thread.

Lockstep (default): publish frame t; wait until every UAV has a valid command for tick t, then
step. If some but not all UAVs have answered within ``command_timeout_s``, or once any agent
has ever commanded and nobody answers within it, the missing UAVs hold their last applied
command and a ``command_timeout`` event is reported in the next frame. A server that has never
received a command waits (like a synchronous simulator waiting for its client).

Real-time: step every ``1 / rate_hz`` seconds with the latest command of each UAV; commands up
to ``stale_ticks`` old are still accepted.

With ``idle_exit_s`` set, :meth:`Host.serve` returns once no client has been seen for that
long (no message, no subscriber of its frames: :mod:`acs_bridge.idle`).

Every start is a new run: a random run id (from the operating system, never from the
world's seeded generators) in ``info`` and every frame, and a liveliness token
``acs/<sim>/alive/<run>`` declared once frame 0 is published, so clients notice a restart.
The host keeps the last frames queryable on ``acs/<sim>/history`` (:mod:`acs_bridge.history`),
gives each UAV one owner (:mod:`acs_bridge.ownership`) and refuses payloads over the caps of
:mod:`acs_bridge.limits` before decoding them.
"""

from __future__ import annotations

import contextlib
import logging
import queue
import secrets
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import zenoh

from acs_bridge import events, keys
from acs_bridge.agent_claim import ClaimBook
from acs_bridge.assignment import check_assignment, not_assigned
from acs_bridge.engine import Engine
from acs_bridge.events import EventKind
from acs_bridge.history import HistoryConfig, HistoryRing, history_message, parse_range
from acs_bridge.history_service import HistoryService
from acs_bridge.idle import IdleWatch
from acs_bridge.ingress import IngressGate
from acs_bridge.limits import limits_for
from acs_bridge.messages import (
    Frame,
    command_from_bytes,
    error_message,
    info_to_message,
    reset_seed_from_bytes,
)
from acs_bridge.ownership import DEFAULT_LEASE_S, OwnerBook
from acs_bridge.rejects import Rejections
from acs_bridge.schema import ProtocolError, short_repr
from acs_bridge.server_metrics import server_metrics
from acs_bridge.shm_frames import FramePublisher
from acs_bridge.stepper import Stepper
from acs_bridge.wake_queue import WakeQueue

log = logging.getLogger("acs.host")

POLL_S = 0.05
"""Longest wait on the queue, so a stop request is noticed quickly."""


@dataclass(frozen=True)
class HostConfig:
    """How the host loop serves its engine."""

    sim: str = "default"
    """Simulation id: the ``<sim>`` in ``acs/<sim>/...``."""
    mode: str = "lockstep"
    """``lockstep`` or ``realtime``."""
    command_timeout_s: float = 5.0
    """Lockstep: wait this long for missing commands before holding them."""
    rate_hz: float = 10.0
    """Real-time: ticks per wall-clock second."""
    stale_ticks: int = 2
    """Real-time: how many ticks late a command may be and still apply."""
    seed: int | None = 0
    """Seed of the reset done at start-up."""
    max_ticks: int | None = None
    """Stop after this many steps (None: run until stopped)."""
    idle_exit_s: float | None = None
    """Stop once no client has been seen for this many seconds (None: never;
    :mod:`acs_bridge.idle`)."""
    run: str | None = None
    """Run id (None: a fresh random one, as every server start should have)."""
    history: HistoryConfig = field(default_factory=HistoryConfig)
    """How many recent frames the ``history`` queryable keeps."""
    lease_s: float = DEFAULT_LEASE_S
    """Seconds an agent keeps its UAVs after its last accepted command."""
    shared_control: bool = False
    """Let several agents command the same UAVs (no ownership)."""
    assignment: dict[str, tuple[str, ...]] = field(default_factory=dict)
    """UAVs reserved for agents (agent -> UAV ids; :mod:`acs_bridge.assignment`)."""
    shm: bool = True
    """Put large frames through Zenoh shared memory (:mod:`acs_bridge.shm_frames`); False
    where the session's Zenoh config turns shared memory off."""

    def __post_init__(self) -> None:
        keys.check_id(self.sim)
        if self.mode not in ("lockstep", "realtime"):
            raise ValueError(f"mode must be 'lockstep' or 'realtime', not {self.mode!r}")
        if not self.command_timeout_s > 0:
            raise ValueError("command_timeout_s must be positive")
        if not self.rate_hz > 0:
            raise ValueError("rate_hz must be positive")
        if self.stale_ticks < 0:
            raise ValueError("stale_ticks must be at least 0")
        if self.idle_exit_s is not None and not self.idle_exit_s > 0:
            raise ValueError("idle_exit_s must be positive")
        if self.run is not None:
            keys.check_id(self.run, "run id")
        if not self.lease_s > 0:
            raise ValueError("lease_s must be positive")


class Host:
    """Serves one engine on one Zenoh session under ``acs/<sim>/``."""

    def __init__(self, engine: Engine, session: zenoh.Session, config: HostConfig) -> None:
        self.engine = engine
        self.config = config
        self.run = config.run or secrets.token_hex(4)
        """This run's id (docs/protocol.md, section 4.1)."""
        self.stepper = Stepper(engine, config.sim, self.run)
        self.limits = limits_for(engine.info)
        self.history = HistoryRing(config.history)
        self.history_service = HistoryService(
            self._answer_history, self._refuse_history, config.history.client_bytes_per_s,
            config.history.total_bytes_per_s, config.history.client_queries)
        """Answers ``history`` queries on a thread of its own, within budgets."""
        self.owners = OwnerBook(config.lease_s, config.shared_control)
        self.assignment = check_assignment(config.assignment, engine.info.agents)
        self.rejections = Rejections(log, "message from a client")
        self.ingress = IngressGate()
        """The per-sender bound of commands waiting for the loop (:mod:`acs_bridge.ingress`)."""
        self.refused = 0
        self.timeouts = 0
        self.metrics = server_metrics(engine.info.n_worlds, engine.info.n_agents)
        """What ``acs-server --metrics`` serves (:mod:`acs_bridge.metrics`)."""
        sim = config.sim
        self._queue: WakeQueue[tuple[str, Any]] = WakeQueue()
        self._info = info_to_message(
            engine.info, sim, config.mode, config.command_timeout_s, config.rate_hz,
            config.stale_ticks, self.run,
            {"limits": self.limits.to_message(), "history": config.history.to_message(),
             "lease_s": config.lease_s, "shared_control": config.shared_control,
             "assignment": {a: list(u) for a, u in self.assignment.items()}})
        self._session = session
        self._frames = session.declare_publisher(
            keys.frame(sim), congestion_control=zenoh.CongestionControl.BLOCK)
        self._frame_out = FramePublisher(self._frames, enabled=config.shm)
        self._monitor = session.declare_publisher(
            keys.monitor(sim), congestion_control=zenoh.CongestionControl.DROP)
        self._errors = session.declare_publisher(
            keys.error(sim), congestion_control=zenoh.CongestionControl.BLOCK)
        put = self._queue.put
        self._declared = [
            session.declare_queryable(keys.info(sim), lambda q: put(("info", q))),
            session.declare_queryable(keys.reset(sim), lambda q: put(("reset", q))),
            session.declare_queryable(keys.latest(sim), lambda q: put(("latest", q))),
            session.declare_queryable(keys.history(sim), self.history_service.submit),
            session.declare_subscriber(keys.all_commands(sim), self._on_command_sample),
            session.liveliness().declare_subscriber(
                keys.agent_claims(sim), self._on_claim_sample, history=True),
        ]
        self.claims = ClaimBook()
        self._token: Any = None
        self._latest_bytes = b""
        self._commanded = False
        self.steps = 0
        """Steps taken since start-up, across resets."""
        self._deadline = 0.0
        self._idle = IdleWatch(config.idle_exit_s, (self._frames, self._monitor))
        self.idle_exited = False
        """Whether :meth:`serve` returned because no client was seen for ``idle_exit_s``."""

    # -- serving ---------------------------------------------------------------------------

    def serve(self, stop: threading.Event | None = None) -> None:
        """Reset, then serve until ``stop`` is set or ``max_ticks`` steps were taken."""
        stop = stop or threading.Event()
        cfg = self.config
        try:
            first = self.stepper.reset(cfg.seed)
        except Exception as exc:
            self._engine_failed(exc)
            raise
        self._publish(first)
        # announced only now: a client that sees the token finds frame 0 on `latest`
        self._token = self._session.liveliness().declare_token(keys.alive(cfg.sim, self.run))
        period = 1.0 / cfg.rate_hz
        next_tick = time.monotonic() + period
        while not stop.is_set():
            if cfg.max_ticks is not None and self.steps >= cfg.max_ticks:
                return
            if self._idle.expired():
                log.warning("no client seen for %gs (--idle-timeout); exiting", cfg.idle_exit_s)
                self.idle_exited = True
                return
            if cfg.mode == "realtime":
                wait = next_tick - time.monotonic()
            else:
                wait = self._deadline - time.monotonic() if self._waiting_on_time() else POLL_S
            with contextlib.suppress(queue.Empty):
                self._handle(*self._queue.get(timeout=min(POLL_S, max(0.0, wait))))
            now = time.monotonic()
            if cfg.mode == "realtime":
                if now >= next_tick:
                    next_tick = max(next_tick + period, now - period)
                    self._step()
            elif self.stepper.book.complete():
                self._step()
            elif self._waiting_on_time() and now >= self._deadline:
                missing = self.stepper.book.missing()
                self.timeouts += 1
                self.metrics.add("acs_server_command_timeouts_total")
                self.stepper.report(events.command_timeout(missing, self.stepper.tick))
                log.warning("tick %d: no command from %s within %.2fs; holding their last "
                            "command", self.stepper.tick, missing, cfg.command_timeout_s)
                self._step()

    def _waiting_on_time(self) -> bool:
        """Lockstep: whether the command timeout is running for this tick."""
        return self._commanded or self.stepper.book.any_staged()

    def _step(self) -> None:
        self.steps += 1
        started = time.perf_counter()
        try:
            frame = self.stepper.step_staged()
        except Exception as exc:
            self._engine_failed(exc)
            raise
        self.metrics.observe("acs_server_step_seconds", time.perf_counter() - started)
        self.metrics.add("acs_server_ticks_total")
        self.metrics.set("acs_server_owners", len(self.owners.owners()))
        self._publish(frame)

    def _engine_failed(self, exc: BaseException) -> None:
        """Say on ``errors`` (code ``engine_failed``) and in the log that the engine raised,
        before the exception ends :meth:`serve` (an engine in a process of its own can die)."""
        reason = f"the engine failed: {type(exc).__name__}: {exc}"
        log.error("tick %d: %s", self.stepper.tick, reason)
        with contextlib.suppress(Exception):   # the report must not hide the failure
            self._errors.put(error_message(self.config.sim, "engine_failed", reason, None,
                                           self.stepper.tick))

    def _publish(self, frame: Frame) -> None:
        payload = frame.to_bytes()
        self._latest_bytes = payload
        self.history.add(frame.seq, payload)
        sent = self._frame_out.put(payload)
        self.metrics.add("acs_server_frames_published_total")
        self.metrics.add("acs_server_frame_bytes_total", len(payload))
        if self._monitor.matching_status.matching:
            self._monitor.put(sent)  # the same shared-memory buffer, not a second copy
        self._deadline = time.monotonic() + self.config.command_timeout_s

    # -- incoming --------------------------------------------------------------------------

    def _handle(self, kind: str, item: Any) -> None:
        self._idle.seen()
        if kind == "command":
            self.ingress.done(item[0].rsplit("/", 1)[-1])
            self._on_command(*item)
            self._report_shed()
            return
        if kind == "claim":
            self._on_claim(*item)
            return
        query: zenoh.Query = item
        try:
            if kind == "info":
                query.reply(keys.info(self.config.sim), self._info)
            elif kind == "latest":
                query.reply(keys.latest(self.config.sim), self._latest_bytes)
            else:
                self._on_reset(query)
        finally:
            query.drop()

    def _answer_history(self, query: zenoh.Query) -> int:
        """Answer a history query with the held frames in ``from``..``to`` (section 8.1), on
        the history service's thread; the bytes sent."""
        sim = self.config.sim
        try:
            start, stop = parse_range(query.parameters)
        except ProtocolError as exc:
            reply = error_message(sim, exc.code, exc.reason, None, None)
            query.reply_err(reply)
            return len(reply)
        reply = history_message(sim, self.run, self.history.window(start, stop))
        self.metrics.add("acs_server_history_queries_total")
        self.metrics.add("acs_server_history_bytes_total", len(reply))
        query.reply(keys.history(sim), reply)
        return len(reply)

    def _refuse_history(self, query: zenoh.Query, reason: str) -> None:
        """Refuse a history query over its client's budget: a ``busy`` reply-error."""
        try:
            self.metrics.add("acs_server_history_refused_total")
            query.reply_err(error_message(self.config.sim, "busy", reason, None, None))
        finally:
            query.drop()

    def _on_command_sample(self, sample: zenoh.Sample) -> None:
        """Zenoh callback: queue a command's key and bytes (only the size of one over the
        cap, so a huge payload is neither copied nor decoded)."""
        key = str(sample.key_expr)
        if not self.ingress.admit(key.rsplit("/", 1)[-1]):
            return                       # its sender has enough waiting: shed, not copied
        size = len(sample.payload)
        payload = sample.payload.to_bytes() if size <= self.limits.max_command_bytes else size
        source = sample.source_info
        sender = None if source is None else str(source.source_id.zid)
        self._queue.put(("command", (key, payload, sender)))

    def _on_claim_sample(self, sample: zenoh.Sample) -> None:
        """Zenoh callback: queue an agent claim token's coming or going."""
        self._queue.put(("claim", (str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)))

    def _on_claim(self, key: str, alive: bool) -> None:
        """Report a second session behind one agent id: an ``error`` with code
        ``duplicate_agent`` and a ``duplicate_agent`` event (the newcomer's acs-agent exits
        by itself, :mod:`acs_bridge.agent_claim`)."""
        holders = self.claims.update(key, alive)
        if holders is None:
            return
        agent, tick = keys.claim_of(key)[0], self.stepper.tick
        reason = (f"Zenoh sessions {holders} all fly as agent {agent!r}; the first keeps it, "
                  "give the others another name (acs-agent --agent NAME)")
        log.error("%s", reason)
        self.metrics.add("acs_server_duplicate_agents_total")
        self._errors.put(error_message(self.config.sim, "duplicate_agent", reason, agent, tick))
        self.stepper.report(events.duplicate_agent(agent, holders, tick))

    def _on_reset(self, query: zenoh.Query) -> None:
        size = len(query.payload) if query.payload is not None else 0
        payload = query.payload.to_bytes() if 0 < size <= self.limits.max_reset_bytes else b""
        try:
            if size > self.limits.max_reset_bytes:
                raise ProtocolError("too_large", f"reset request of {size} bytes is over the "
                                    f"{self.limits.max_reset_bytes}-byte cap")
            if not payload:  # e.g. a wildcard query for acs/<sim>/** must not reset anything
                raise ProtocolError("malformed", "a reset query needs a 'reset' message payload")
            seed = reset_seed_from_bytes(payload)
            frame = self.stepper.reset(seed)
        except (ProtocolError, ValueError) as exc:
            error = exc if isinstance(exc, ProtocolError) else ProtocolError("bad_value", str(exc))
            self._refuse(error, agent=None, tick=None, kind=EventKind.REFUSED_RESET)
            query.reply_err(error_message(self.config.sim, error.code, error.reason, None, None))
            return
        except Exception as exc:
            self._engine_failed(exc)
            raise
        self._commanded = False  # back to waiting for agents, as after start-up
        self._publish(frame)
        query.reply(keys.reset(self.config.sim), self._latest_bytes)

    def _on_command(self, key: str, payload: bytes | int, sender: str | None) -> None:
        agent = key.rsplit("/", 1)[-1]
        tick = self.stepper.tick
        command = None
        try:
            if isinstance(payload, int):
                raise ProtocolError("too_large", f"command of {payload} bytes is over the "
                                    f"{self.limits.max_command_bytes}-byte cap")
            command = command_from_bytes(payload, self.engine.info.n_worlds, self.config.sim)
            if command.agent != agent:
                raise ProtocolError("unknown_agent", f"command on key cmd/{agent} says it is "
                                    f"from agent {short_repr(command.agent)}")
            stale = self.config.stale_ticks if self.config.mode == "realtime" else 0
            unit = self.stepper.book.validate(command, tick, stale)
            if others := not_assigned(self.assignment, agent, command.uavs):
                raise ProtocolError("not_assigned", f"UAVs {list(others)} are assigned to "
                                    "other agents (acs-server --assign)")
        except ProtocolError as exc:
            if exc.code == "stale_tick" and (   # a second agent in lockstep is always late:
                    conflict := self.owners.check(agent, command.uavs, time.monotonic())):
                self._refuse_owner(agent, conflict.owner, conflict.uavs, tick, command.tick,
                                   sender)
                return                           # its staleness must not hide the conflict
            self._refuse(exc, agent=agent, tick=tick,
                         command_tick=None if command is None else command.tick, sender=sender)
            return
        now = time.monotonic()
        conflict = self.owners.check(agent, command.uavs, now)
        if conflict is not None:
            self._refuse_owner(agent, conflict.owner, conflict.uavs, tick, command.tick, sender)
            return
        self.owners.claim(agent, command.uavs, now)
        self.stepper.book.stage(command, unit)
        self.metrics.add("acs_server_commands_accepted_total")
        self._commanded = True

    def _report_shed(self) -> None:
        """Log (at most once a second) and count the commands the ingress bound shed."""
        for sender, count in self.ingress.shed_report().items():
            self.metrics.add("acs_server_commands_shed_total", count)
            log.warning("shed %d commands from %r: %d of its commands were waiting already "
                        "(a sender that floods its key is held to that many)", count, sender,
                        self.ingress.per_sender)

    def _refuse_owner(self, agent: str, owner: str, uavs: tuple[str, ...], tick: int,
                      command_tick: int, sender: str | None) -> None:
        """Refuse a command for UAVs ``owner`` holds: an error to ``agent`` and an
        ``owner_conflict`` event (not a ``refused_command`` one) in the next frame."""
        self.refused += 1
        self.metrics.add("acs_server_refused_total", code="owner_conflict")
        reason = (f"UAVs {list(uavs)} are commanded by agent {owner!r}; they are yours once "
                  f"it has been silent for {self.config.lease_s:g}s (or run the server with "
                  "--shared-control)")
        self.rejections.reject("owner_conflict", f"{agent}: {reason}")
        self._errors.put(error_message(self.config.sim, "owner_conflict", reason, agent, tick,
                                       command_tick, sender))
        self.stepper.report(events.owner_conflict(agent, owner, uavs, tick))

    def _refuse(self, exc: ProtocolError, agent: str | None, tick: int | None,
                kind: EventKind = EventKind.REFUSED_COMMAND,
                command_tick: int | None = None, sender: str | None = None) -> None:
        """Report a refused message on the error key and in the next frame's events."""
        self.refused += 1
        self.metrics.add("acs_server_refused_total", code=exc.code)
        self.rejections.reject(exc.code, f"from {agent or '?'}: {exc.reason}")
        self._errors.put(error_message(self.config.sim, exc.code, exc.reason, agent, tick,
                                       command_tick, sender))
        self.stepper.report_refusal(exc, agent, tick, kind)

    def close(self) -> None:
        """Undeclare everything this host declared (the session stays open)."""
        pool = self._frame_out.pool
        if pool.shared or pool.full:
            log.info("frames put through shared memory: %d, as plain bytes: %d (%d of them "
                     "because the pool was full)", pool.shared, pool.plain, pool.full)
        if self._token is not None:
            self._token.undeclare()
        for entity in (*self._declared, self._frames, self._monitor, self._errors):
            entity.undeclare()
        self.history_service.close()
        self.engine.close()

