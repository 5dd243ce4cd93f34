"""Lazily read frames equal eagerly decoded ones, and refuse exactly what those refuse.

``read_frame`` reads a frame laid out as the built-in engines write it through its
:class:`~acs_bridge.frame_layout.FrameLayout` (arrays built on first read) and decodes any other
payload eagerly. Real frames (K = 1 and K = 1024, reset and stepped, with every kind of
event) must give the same arrays, bit for bit, and the same events both ways; any damage to
a real frame must be refused with the same code and reason both ways, or accepted both ways
with the same contents.
"""

from __future__ import annotations

import dataclasses
import pickle
import threading
from functools import cache
from typing import Any

import msgpack
import numpy as np
import pytest
from junk import FRAME_MUTATORS, plain

from acs_bridge import events
from acs_bridge.client import GatewayError
from acs_bridge.engine import EngineInfo, StepResult
from acs_bridge.events import EventKind
from acs_bridge.frame_layout import LazyStepResult
from acs_bridge.local import LocalBackend
from acs_bridge.messages import Command, Frame
from acs_bridge.schema import ProtocolError, blob_header, packed
from acs_bridge.validate import read_frame
from agents.pilots.scripted import GreedyPolicy
from bench.measure import fixed_command, wargame_stepper
from sim_server.config import load_scenario
from sim_server.engine import AcsEngine
from sim_server.engines import make_engine

ARRAYS = ("obs", "reward", "terminated", "truncated", "episode", "episode_step", "reset")
GROUPS = ("uav", "radar", "target")
APPLIED = ("applied_velocity", "applied_direction", "applied_source")


@cache
def stepped(worlds: int) -> tuple[EngineInfo, tuple[bytes, ...]]:
    """A reset frame and three steps of the benchmark's wargame with ``worlds`` worlds."""
    stepper = wargame_stepper(worlds)
    info = stepper.engine.info
    velocity, direction = fixed_command(worlds)
    frames = [stepper.latest] + [
        stepper.step(Command("t", stepper.tick, info.agents, velocity, direction))
        for _ in range(3)]
    return info, tuple(frame.to_bytes() for frame in frames)  # type: ignore[union-attr]


@cache
def flown() -> tuple[EngineInfo, tuple[bytes, ...]]:
    """Frames of 8 worlds flown greedily: arrivals, detections, collisions, episode ends and
    resets, a refused command and a refused reset, and every gateway event (the cap too)."""
    with LocalBackend(AcsEngine(load_scenario("wargame", agents=4), n_worlds=8),
                      sim="lazy") as backend:
        policy = GreedyPolicy(backend.info.engine)
        frames = [backend.reset(seed=3)]
        for tick in range(140):
            if tick == 5:
                with pytest.raises(GatewayError, match="bad_value"):
                    backend.step(np.full((8, 4), 500.0), np.ones((8, 4, 3)))
            if tick == 6:
                with pytest.raises(GatewayError, match="bad_value"):
                    backend.reset(seed=-1)
            if tick == 7:
                gateway_events(backend)
            frames.append(backend.step(*policy.act(frames[-1].state.obs)))
        return backend.info.engine, tuple(frame.to_bytes() for frame in frames)


def gateway_events(backend: LocalBackend) -> None:
    """Every gateway event for the next frame, beyond the cap (so ``events_dropped`` too)."""
    stepper = backend.stepper
    stepper.report(events.duplicate_agent("a", ["s1", "s2"], 0))
    for i in range(stepper.max_gateway_events + 2):
        stepper.report(events.command_timeout(["uav_1"], i) if i % 2 else
                       events.owner_conflict("b", "a", ["uav_0"], i))


def all_frames() -> list[tuple[EngineInfo, bytes]]:
    return [(info, payload) for info, payloads in (stepped(1), stepped(1024), flown())
            for payload in payloads]


def assert_same_array(lazy: Any, eager: Any, name: str) -> None:
    """Same type, dtype, shape, bytes and flags (read-only, aligned, C order)."""
    assert type(lazy) is np.ndarray and type(eager) is np.ndarray, name
    assert (lazy.dtype, lazy.shape) == (eager.dtype, eager.shape), name
    assert lazy.tobytes() == eager.tobytes(), name
    for flag in ("writeable", "aligned", "c_contiguous", "owndata"):
        assert getattr(lazy.flags, flag) == getattr(eager.flags, flag), (name, flag)
    assert not lazy.flags.writeable and type(lazy.base) is type(eager.base) is bytes, name


def assert_same_frame(lazy: Frame, eager: Frame) -> None:
    """Every field of the two frames reads the same."""
    assert (lazy.sim, lazy.run, lazy.seq, lazy.tick) == (eager.sim, eager.run, eager.seq,
                                                         eager.tick)
    assert type(lazy.time_s) is type(eager.time_s) is float and lazy.time_s == eager.time_s
    for name in ARRAYS:
        assert_same_array(getattr(lazy.state, name), getattr(eager.state, name), name)
    for group in GROUPS:
        a, b = getattr(lazy.state, group), getattr(eager.state, group)
        assert type(a) is dict and list(a) == list(b), group
        for key in a:
            assert_same_array(a[key], b[key], f"{group}.{key}")
    assert lazy.state.events == eager.state.events
    assert [list(e) for e in lazy.state.events] == [list(e) for e in eager.state.events]
    for name in APPLIED:
        a, b = getattr(lazy, name), getattr(eager, name)
        assert (a is None) == (b is None), name
        if a is not None:
            assert_same_array(a, b, name)


def outcome(payload: bytes, info: EngineInfo, lazy: bool) -> tuple[str, str] | Frame:
    """The frame ``read_frame`` accepts, or the code and reason it refuses with."""
    try:
        return read_frame(payload, info, lazy=lazy)
    except ProtocolError as exc:
        return exc.code, exc.reason


def assert_same_outcome(payload: bytes, info: EngineInfo) -> None:
    lazy, eager = outcome(payload, info, True), outcome(payload, info, False)
    if isinstance(eager, tuple):
        assert lazy == eager
    else:
        assert isinstance(lazy, Frame), lazy
        assert_same_frame(lazy, eager)


def test_real_frames_read_lazily_equal_eager_ones() -> None:
    kinds: set[str] = set()
    for info, payload in all_frames():
        lazy, eager = read_frame(payload, info), read_frame(payload, info, lazy=False)
        assert type(lazy.state) is LazyStepResult, "a built-in engine's frame takes the layout"
        assert type(eager.state) is StepResult
        assert_same_frame(lazy, eager)
        assert lazy.to_bytes() == payload
        kinds.update(e["kind"] for e in lazy.state.events)
    assert kinds == set(EventKind), "every kind of event was read"


@pytest.mark.parametrize(("engine", "scenario", "kernel"), [
    ("acs-like", "wargame", "numpy"), ("acs-like", "wargame", None),
    ("acs-like", "wargame_po", None), ("mpe", "simple_spread", None),
    ("jsbsim", "wargame", None)])
def test_every_engines_frames_take_the_layout(engine: str, scenario: str,
                                              kernel: str | None) -> None:
    with LocalBackend(make_engine(engine, scenario, 3, 2, kernel), sim="lazy") as backend:
        info = backend.info.engine
        frames = [backend.reset(seed=1)] + [backend.step(
            np.full((2, 3), (info.v_min + info.v_max) / 2), np.ones((2, 3, 3)))
            for _ in range(2)]
    for frame in frames:
        lazy = read_frame(frame.to_bytes(), info)
        assert type(lazy.state) is LazyStepResult
        assert_same_frame(lazy, read_frame(frame.to_bytes(), info, lazy=False))


def test_fields_are_built_on_first_read_once() -> None:
    info, payloads = stepped(1024)
    state = read_frame(payloads[1], info).state
    assert isinstance(state, StepResult)
    obs = state.obs
    assert state.obs is obs and "uav" not in vars(state) and "_payload" in vars(state)
    assert state.uav is state.uav and list(state.uav) == ["enu", "lla", "ecef", "vel_enu",
                                                           "status"]
    lazy_names = {f.name for f in dataclasses.fields(StepResult)} - {"events"}
    assert set(vars(state)["_pending"]) == lazy_names
    assert not any(hasattr(StepResult, name) for name in lazy_names), \
        "a default of StepResult would be hidden by the lazy field"
    assert all(name in vars(LazyStepResult) for name in lazy_names)
    for name in lazy_names:
        getattr(state, name)
    assert "_payload" not in vars(state), "the payload goes once every field is built"
    assert state.obs is obs
    with pytest.raises(AttributeError, match="nope"):
        state.nope  # noqa: B018
    state = read_frame(payloads[1], info).state
    state.obs = obs  # set before it was built: built never, and the payload stays
    for name in lazy_names - {"obs"}:
        getattr(state, name)
    assert state.obs is obs and "_payload" in vars(state)


def test_threads_reading_one_frame_get_the_same_arrays() -> None:
    info, payloads = stepped(1024)
    names = [f.name for f in dataclasses.fields(StepResult)]
    for _ in range(5):
        state = read_frame(payloads[2], info).state
        barrier = threading.Barrier(4)
        seen: list[list[Any]] = []

        def read(state: StepResult = state, barrier: threading.Barrier = barrier,
                 seen: list[list[Any]] = seen) -> None:
            barrier.wait()
            seen.append([getattr(state, name) for name in names])
        threads = [threading.Thread(target=read) for _ in range(4)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
        assert all(all(a is b for a, b in zip(got, seen[0], strict=True)) for got in seen)
        assert "_payload" not in vars(state)


def test_a_lazy_state_copies_pickles_and_replaces_as_a_step_result() -> None:
    info, payloads = stepped(1)
    eager = read_frame(payloads[2], info, lazy=False)
    for make in (lambda s: pickle.loads(pickle.dumps(s)),
                 lambda s: dataclasses.replace(s, events=list(s.events))):
        frame = read_frame(payloads[2], info)
        assert_same_frame(dataclasses.replace(frame, state=make(frame.state)), eager)
    state = read_frame(payloads[2], info).state
    assert dataclasses.asdict(state).keys() == dataclasses.asdict(eager.state).keys()
    state.obs = np.zeros(3)
    assert state.obs.shape == (3,)


def reordered(payload: bytes, blob_keys: bool = False) -> bytes:
    """The same frame with its top-level keys (or each blob's keys) in reverse order."""
    message = plain(payload)
    if blob_keys:
        for group in GROUPS:
            message[group] = {k: dict(reversed(v.items())) for k, v in message[group].items()}
        return msgpack.packb(message, use_bin_type=True)
    return msgpack.packb(dict(reversed(message.items())), use_bin_type=True)


def test_other_layouts_and_buffers_are_read_eagerly_and_equal() -> None:
    info, payloads = flown()
    for payload in payloads[::20]:
        eager = read_frame(payload, info, lazy=False)
        extra = plain(payload)
        extra["note"] = "a field this reader does not know"
        for other in (reordered(payload), reordered(payload, blob_keys=True),
                      msgpack.packb(extra, use_bin_type=True), bytearray(payload),
                      memoryview(payload)):
            frame = read_frame(other, info)  # type: ignore[arg-type]
            assert type(frame.state) is StepResult
            assert_same_frame(frame, eager)


def test_every_mutated_frame_gets_the_eager_verdict() -> None:
    (small, steps), (flown_info, flights) = stepped(1), flown()
    templates = [(small, steps[0]), (small, steps[1]), *((flown_info, payload) for payload
                                                          in flights if plain(payload)["events"])]
    for index, (info, payload) in enumerate(templates[:12]):
        template = plain(payload)
        for seed in range(110):
            mutate = FRAME_MUTATORS[seed % len(FRAME_MUTATORS)]
            assert_same_outcome(mutate(template, np.random.default_rng([index, seed])), info)


def test_flipped_and_cut_bytes_get_the_eager_verdict() -> None:
    info, payloads = stepped(1)
    for payload in payloads[:2]:
        for at in range(len(payload)):
            for xor in (0x01, 0x80):
                damaged = bytearray(payload)
                damaged[at] ^= xor
                assert_same_outcome(bytes(damaged), info)
            assert_same_outcome(payload[:at], info)
        assert_same_outcome(payload + b"\x00", info)
    info, payloads = flown()
    rng = np.random.default_rng(7)
    for payload in payloads:
        if not plain(payload)["events"]:
            continue
        for _ in range(20):
            damaged = bytearray(payload)
            for at in rng.integers(len(payload), size=int(rng.integers(1, 4))):
                damaged[at] ^= int(rng.integers(1, 256))
            assert_same_outcome(bytes(damaged), info)


def test_a_frame_of_another_info_is_refused_the_same_way() -> None:
    info, payloads = stepped(1)
    other = dataclasses.replace(info, n_targets=info.n_targets + 1)
    for payload in payloads:
        assert_same_outcome(payload, other)
        assert isinstance(outcome(payload, other, True), tuple)


@pytest.mark.parametrize("size", [0, 1, 255, 256, 65535, 65536, 70000])
def test_blob_header_is_what_encode_writes(size: int) -> None:
    for dtype, shape in ((np.dtype("|u1"), (size,)), (np.dtype("|u1"), (1, size, 1))):
        data = bytes(range(256)) * (size // 256) + bytes(size % 256)
        expected = packed({"dtype": "uint8", "shape": list(shape), "data": data})
        assert blob_header(dtype, shape) + data == expected
