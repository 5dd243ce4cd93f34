"""The sessions the worked example of docs/protocol.md (section 10) shows, captured from real
``acs-server`` processes.

:func:`capture` starts three servers at once (the example's own, a K = 4 one flown by the
greedy policy for engine events, one with a short command timeout) and drives each as the
section narrates. The example's session is the client of :mod:`study.doc_client` (raw zenoh
and msgpack); the greedy run is the reference client. Every payload is kept as received; the
only change is the run id, new on every start, which :func:`capture` replaces by
:data:`EXAMPLE_RUN` (of the same length, so every byte count stays true).
"""

from __future__ import annotations

import contextlib
import dataclasses
import queue
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import zenoh

from acs_bridge.client import Client
from acs_bridge.events import EventKind
from agents.pilots.scripted import GreedyPolicy
from launch.stack import RAW, Stack
from launch.watch import wait_until_serving
from study import doc_client
from study.doc_client import VERSION, pack

SIM = "doc"
"""The example's simulation id."""
AGENT = "doc_agent"
"""The example's agent id."""
EXAMPLE_RUN = "5b1e0c7a"
"""The run id the example shows in place of the real one."""
SEED = 7
"""Seed of the example's reset."""
EVENTS_SEED = 4
"""Seed of the greedy run's reset: a layout whose run shows every engine event kind within
about 120 ticks (with seed 7 the first collision comes after 1100)."""
WAIT_S = 20.0
"""Deadline of every wait."""
EXAMPLE_FLAGS = ("--scenario", "wargame", "--agents", "3")
"""``acs-server`` flags of the example's server (besides ``--sim``)."""
EVENTS_FLAGS = (*EXAMPLE_FLAGS, "--worlds", "4")
"""Flags of the longer run whose engine events the example shows."""
TIMEOUT_FLAGS = (*EXAMPLE_FLAGS, "--command-timeout", "0.5")
"""Flags of the run whose ``command_timeout`` event the example shows."""
ENGINE_KINDS = (EventKind.DETECTION, EventKind.ARRIVAL, EventKind.COLLISION,
                EventKind.EPISODE_END, EventKind.RESET)
"""The built-in engine's event kinds, the first of each shown."""
MAX_EVENT_TICKS = 1000
"""Longest the greedy run flies looking for every engine event kind."""
SPEED = 30.0
"""The example's commanded speed, m/s."""
DIRECTION = (3.0, 4.0, 9.0)
"""The example's commanded direction, ENU."""
MALFORMED = b"\x93\x01\x02"
"""Step 7's payload: an array announced with 3 elements, 2 given."""
BIG_STRING = 10_000_000
"""Length of step 9's oversized ``protocol`` string."""
HISTORY_SELECTOR = "history?from=1;to=2"
"""Step 8's query, after ``acs/<sim>/``."""


class CaptureError(RuntimeError):
    """The server did not behave as the example narrates (e.g. it stepped on a timeout)."""


@dataclass(frozen=True)
class EngineEvent:
    """The first event of one engine kind in the greedy run, with its frame's flags."""

    event: dict[str, Any]
    """The event as decoded."""
    tick: int
    """The tick of the frame it came in."""
    reset: list[bool]
    """The frame's ``reset`` flags."""
    source: list[list[int]]
    """The frame's ``applied.source``."""


@dataclass(frozen=True)
class Capture:
    """What the example shows, as received (run id replaced)."""

    alive_key: str
    """Key of the liveliness sample the client gets first."""
    info_key: str
    """Key of the ``info`` reply."""
    info: bytes
    """The ``info`` reply."""
    reset_request: bytes
    """Step 3's payload."""
    reset_key: str
    """Key of the ``reset`` reply."""
    frames: list[bytes]
    """Frames 0 (the reset reply, also published) to 4."""
    commands: list[bytes]
    """The commands for ticks 0 to 3."""
    version1: bytes
    """Step 6's version-1 message."""
    version_error: bytes
    """The error it got."""
    malformed_error: bytes
    """The error step 7's bytes got."""
    history: bytes
    """Step 8's reply."""
    big_bytes: int
    """Size of step 9's payload."""
    big_error: bytes
    """The error it got."""
    engine_events: list[EngineEvent]
    """The first event of each of :data:`ENGINE_KINDS`, in the order they came."""
    timeout_frame: bytes
    """Frame 2 of the timeout run (the command for tick 1 named only the first UAV)."""


class Session:
    """One raw client session: frame, error and liveliness queues, a BLOCK command publisher."""

    def __init__(self, session: zenoh.Session, sim: str, agent: str) -> None:
        self.session, self.sim = session, sim
        self.frames: queue.Queue[bytes] = queue.Queue()
        self.errors: queue.Queue[bytes] = queue.Queue()
        self.alive: queue.Queue[str] = queue.Queue()
        session.declare_subscriber(f"acs/{sim}/frame", lambda s: self.frames.put(_bytes(s)))
        session.declare_subscriber(f"acs/{sim}/error", lambda s: self.errors.put(_bytes(s)))
        session.liveliness().declare_subscriber(
            f"acs/{sim}/alive/*", lambda s: self.alive.put(f"{s.kind} {s.key_expr}"),
            history=True)
        self.publisher = session.declare_publisher(
            f"acs/{sim}/cmd/{agent}", congestion_control=zenoh.CongestionControl.BLOCK)

    def ask(self, key: str, payload: bytes | None = None) -> tuple[bytes, str]:
        """A query under ``acs/<sim>/`` that must be answered ok: (payload, reply key)."""
        ok, reply, reply_key = doc_client.query(self.session, f"acs/{self.sim}/{key}", payload,
                                                WAIT_S)
        if not ok or reply_key is None:
            raise CaptureError(f"{key}: refused: {doc_client.decode(reply)}")
        return reply, reply_key

    def put(self, payload: bytes, replies: queue.Queue[bytes]) -> bytes:
        """Publish on the command key; the next message on ``replies``."""
        self.publisher.put(payload)
        return take(replies, "the reply")

    def quiet(self) -> None:
        """Raise if a frame or an error came that the narration has no place for."""
        for name, inbox in (("frame", self.frames), ("error", self.errors)):
            if not inbox.empty():
                raise CaptureError(
                    f"an unexpected message on {name} (on a loaded machine a command can miss "
                    f"its timeout: run again): {str(doc_client.decode(inbox.get()))[:300]}")


def _bytes(sample: zenoh.Sample) -> bytes:
    return sample.payload.to_bytes()


def take(q: queue.Queue, what: str) -> Any:
    """The next item of ``q``, within :data:`WAIT_S`."""
    try:
        return q.get(timeout=WAIT_S)
    except queue.Empty:
        raise CaptureError(f"nothing on {what} within {WAIT_S:g}s") from None


def steady_command(tick: int, uavs: list[str]) -> bytes:
    """The example's command (one world): every UAV named at :data:`SPEED` toward
    :data:`DIRECTION`."""
    shape = (1, len(uavs))
    return doc_client.command(SIM, AGENT, tick, uavs, np.full(shape, SPEED),
                              np.broadcast_to(np.array(DIRECTION), (*shape, 3)))


def reset_request() -> bytes:
    """Step 3's payload: a reset with :data:`SEED`."""
    return pack({"protocol": VERSION, "kind": "reset", "seed": SEED})


def _example(session: Session) -> dict[str, Any]:
    """Steps 1 to 9 of the section (everything but the engine events and the timeout)."""
    alive = take(session.alive, "the liveliness subscriber")
    if not alive.startswith(f"{zenoh.SampleKind.PUT} "):
        raise CaptureError(f"the first liveliness sample is not a PUT: {alive}")
    info, info_key = session.ask("info")
    uavs = doc_client.unpack(info, "info")["agents"]
    frame0, reset_key = session.ask("reset", reset_request())
    if take(session.frames, "frame") != frame0:
        raise CaptureError("the reset reply and the published frame 0 differ")
    frames, commands = [frame0], [steady_command(tick, uavs) for tick in range(4)]
    frames += [session.put(commands[tick], session.frames) for tick in range(3)]
    version1 = pack({"protocol": 1, "kind": "command", "sim": SIM, "agent": AGENT, "tick": 3})
    version_error = session.put(version1, session.errors)
    malformed_error = session.put(MALFORMED, session.errors)
    frames.append(session.put(commands[3], session.frames))
    history, _ = session.ask(HISTORY_SELECTOR)
    big = pack({"protocol": "x" * BIG_STRING, "kind": "command"})
    big_error = session.put(big, session.errors)
    session.quiet()
    return dict(alive_key=alive.split()[-1], info_key=info_key, info=info,
                reset_request=reset_request(), reset_key=reset_key, frames=frames,
                commands=commands, version1=version1, version_error=version_error,
                malformed_error=malformed_error, history=history, big_bytes=len(big),
                big_error=big_error)


def _timeout_frame(session: Session) -> bytes:
    """Frame 2 of a run whose command for tick 1 names only the first UAV."""
    uavs = doc_client.unpack(session.ask("info")[0], "info")["agents"]
    session.ask("reset", reset_request())
    take(session.frames, "frame")
    session.put(steady_command(0, uavs), session.frames)
    frame2 = session.put(steady_command(1, uavs[:1]), session.frames)
    session.quiet()
    return frame2


def _engine_events(endpoint: str) -> list[EngineEvent]:
    """The first event of each engine kind while the greedy policy flies."""
    seen: dict[str, EngineEvent] = {}
    with Client(sim=SIM, connect=endpoint, agent=AGENT, timeout_s=WAIT_S) as client:
        policy = GreedyPolicy(client.info.engine)
        frame = client.reset(seed=EVENTS_SEED)
        while len(seen) < len(ENGINE_KINDS) and frame.tick < MAX_EVENT_TICKS:
            frame = client.step(*policy.act(frame.state.obs))
            for event in frame.state.events:
                if event["kind"] in ENGINE_KINDS and event["kind"] not in seen:
                    seen[event["kind"]] = EngineEvent(
                        dict(event), frame.tick, frame.state.reset.tolist(),
                        np.asarray(frame.applied_source).tolist())
    if len(seen) < len(ENGINE_KINDS):
        raise CaptureError(f"the greedy run showed only {sorted(seen)} in "
                           f"{MAX_EVENT_TICKS} ticks")
    return list(seen.values())


@contextlib.contextmanager
def _servers(*flag_sets: tuple[str, ...]) -> Iterator[list[str]]:
    """Servers with these flags (and ``--sim doc``), started together; their endpoints."""
    with contextlib.ExitStack() as stacks:
        started = []
        for flags in flag_sets:
            stack = stacks.enter_context(Stack(SIM))
            spec = dataclasses.replace(RAW, extra=(*flags, "--log-level", "ERROR"))
            started.append((stack, stack.start_command("server", stack.server_command(spec))))
        for stack, proc in started:
            wait_until_serving(proc, stack.serving)
        yield [stack.endpoint for stack, _ in started]


def _raw(endpoint: str) -> contextlib.AbstractContextManager[zenoh.Session]:
    return zenoh.open(doc_client.client_config(endpoint))


def capture() -> Capture:
    """Run the three sessions and return what they showed, the run id replaced."""
    with _servers(EXAMPLE_FLAGS, EVENTS_FLAGS, TIMEOUT_FLAGS) as (example, events, timeout):
        with _raw(example) as zs:
            session = Session(zs, SIM, AGENT)
            parts = _example(session)
        run = doc_client.unpack(parts["info"], "info")["run"]
        with _raw(timeout) as zs:
            parts["timeout_frame"] = _timeout_frame(Session(zs, SIM, AGENT))
        parts["engine_events"] = _engine_events(events)
    return Capture(**{name: _example_run(value, run) for name, value in parts.items()})


def _example_run(value: Any, run: str) -> Any:
    """``value`` with the run id (a msgpack str, or a key chunk) replaced by the example's."""
    if isinstance(value, bytes):
        return value.replace(b"\xa8" + run.encode(), b"\xa8" + EXAMPLE_RUN.encode())
    if isinstance(value, str):
        return value.replace(run, EXAMPLE_RUN)
    if isinstance(value, list):
        return [_example_run(item, run) for item in value]
    return value
