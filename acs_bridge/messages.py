"""Typed views of the protocol's messages and their conversion to and from wire bytes.

``schema`` does the bytes; this module says which fields each message holds. Arrays are
decoded into read-only numpy arrays. A :class:`FrameLayout` reads a frame of known array
shapes without building its arrays: its :class:`LazyStepResult` builds each on first read.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from dataclasses import field as dataclass_field
from typing import Any

import numpy as np

from acs_bridge.engine import EngineInfo, ObservationField, StepResult
from acs_bridge.limits import Limits
from acs_bridge.schema import (
    PROTOCOL_VERSION,
    ProtocolError,
    array_field,
    blob_header,
    clip_reason,
    decode,
    encode,
    field,
    map_header,
    packed,
    short_repr,
    unpack_exact,
    unpack_values,
)

COMMAND_SOURCES = {"command": 0, "held": 1, "reset": 2}
"""Codes of ``applied.source``: how each UAV's applied command came about."""


def info_to_message(info: EngineInfo, sim: str, mode: str, command_timeout_s: float,
                    rate_hz: float, stale_ticks: int, run: str = "local",
                    serving: Mapping[str, Any] | None = None) -> bytes:
    """Encode an :class:`EngineInfo` as the ``info`` message of run ``run`` of simulation
    ``sim``; ``serving`` adds the server's facts (``limits``, ``history``, ``lease_s``,
    ``shared_control``, ``assignment``)."""
    return encode("info", {
        "sim": sim,
        "run": run,
        "engine": info.engine,
        "scenario": info.scenario,
        "mode": mode,
        "command_timeout_s": command_timeout_s,
        "rate_hz": rate_hz,
        "stale_ticks": stale_ticks,
        "agents": list(info.agents),
        "n_worlds": info.n_worlds,
        "n_radars": info.n_radars,
        "n_targets": info.n_targets,
        "dt": info.dt,
        "max_steps": info.max_steps,
        "origin": {"lat": info.origin[0], "lon": info.origin[1], "alt": info.origin[2]},
        "observation": {
            "size": info.obs_size,
            "fields": [{"name": f.name, "size": f.size, "unit": f.unit,
                        "description": f.description} for f in info.observation],
        },
        "action": {
            "velocity": {"unit": "m/s", "min": info.v_min, "max": info.v_max},
            "direction": {"frame": "ENU", "size": 3,
                          "note": "horizontal part is used; normalised by the server"},
        },
        "details": info.details,
        **(serving or {}),
    })


@dataclass(frozen=True)
class RemoteInfo:
    """The ``info`` message as a client sees it: the engine info plus serving parameters."""

    sim: str
    """Simulation id (the ``<sim>`` of the key space)."""
    mode: str
    """``lockstep`` or ``realtime``."""
    command_timeout_s: float
    """Lockstep: how long the server waits for missing commands before holding them."""
    engine: EngineInfo
    """What the engine said about itself."""
    rate_hz: float = 0.0
    """Real-time mode: ticks per second (informative in lockstep)."""
    stale_ticks: int = 0
    """Real-time mode: how many ticks late a command may be and still apply."""
    run: str = "local"
    """The run id: new on every server start (``local`` in process)."""
    limits: Limits | None = None
    """The size caps (None: not announced)."""
    history: dict[str, int] = dataclass_field(default_factory=dict)
    """``frames``, ``bytes``, ``reply_bytes`` of the history the server keeps ({}: none)."""
    lease_s: float = 0.0
    """How long an agent's UAVs stay its own after its last accepted command."""
    shared_control: bool = False
    """Whether several agents may command the same UAVs (no ownership)."""
    assignment: dict[str, tuple[str, ...]] = dataclass_field(default_factory=dict)
    """UAVs reserved for agents (agent -> UAV ids; {}: none reserved)."""


def info_from_message(payload: bytes) -> RemoteInfo:
    """Decode an ``info`` message; raises :class:`ProtocolError` if it is malformed."""
    m = decode(payload, "info")
    try:
        return _info_fields(m)
    except ProtocolError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise ProtocolError("malformed", f"info message is incomplete ({exc!s:.80})") from None


def _info_fields(m: dict[str, Any]) -> RemoteInfo:
    """The :class:`RemoteInfo` of a decoded ``info`` message (may raise KeyError etc.)."""
    origin = field(m, "origin", dict)
    obs = field(m, "observation", dict)
    action = field(m, "action", dict)
    engine = EngineInfo(
        engine=field(m, "engine", str),
        scenario=field(m, "scenario", str),
        agents=tuple(field(m, "agents", list)),
        n_worlds=field(m, "n_worlds", int),
        n_radars=field(m, "n_radars", int),
        n_targets=field(m, "n_targets", int),
        dt=float(field(m, "dt", (int, float))),
        max_steps=field(m, "max_steps", int),
        origin=(float(origin["lat"]), float(origin["lon"]), float(origin["alt"])),
        observation=tuple(ObservationField(name=f["name"], size=f["size"],
                                           unit=f.get("unit", ""),
                                           description=f.get("description", ""))
                          for f in obs["fields"]),
        v_min=float(action["velocity"]["min"]),
        v_max=float(action["velocity"]["max"]),
        details=field(m, "details", dict),
    )
    if not all(isinstance(a, str) for a in engine.agents) or not all(
            isinstance(f.name, str) and type(f.size) is int for f in engine.observation):
        raise ProtocolError("malformed", "info agents or observation fields are not well typed")
    history = m.get("history") or {}
    assignment = dict(m.get("assignment") or {})
    if not all(isinstance(a, str) and isinstance(u, list) and all(isinstance(x, str) for x in u)
               for a, u in assignment.items()):
        raise ProtocolError("malformed", "info assignment is not a map of str to str arrays")
    return RemoteInfo(sim=field(m, "sim", str), mode=field(m, "mode", str),
                      command_timeout_s=float(field(m, "command_timeout_s", (int, float))),
                      engine=engine, rate_hz=float(m.get("rate_hz", 0.0)),
                      stale_ticks=int(m.get("stale_ticks", 0)), run=field(m, "run", str),
                      limits=Limits.from_message(m.get("limits")),
                      history={k: int(v) for k, v in dict(history).items()},
                      lease_s=float(m.get("lease_s", 0.0)),
                      shared_control=bool(m.get("shared_control", False)),
                      assignment={a: tuple(u) for a, u in assignment.items()})


@dataclass
class Frame:
    """One tick of all K worlds: the engine's state plus the commands that produced it."""

    sim: str
    """Simulation id."""
    tick: int
    """Server tick; 0 right after a reset, +1 per step."""
    time_s: float
    """Simulated seconds since the reset (tick x dt)."""
    state: StepResult
    """Observations, rewards, flags, entity truth and events."""
    applied_velocity: np.ndarray | None
    """(K, N) speeds applied to reach this frame, m/s; ``None`` for a reset frame."""
    applied_direction: np.ndarray | None
    """(K, N, 3) unit ENU directions applied; ``None`` for a reset frame."""
    applied_source: np.ndarray | None
    """(K, N) uint8 codes from :data:`COMMAND_SOURCES`; ``None`` for a reset frame."""
    run: str = "local"
    """Run id of the server that made it (new on every server start)."""
    seq: int | None = None
    """Publication number within the run: +1 per frame, never rewinds (a reset rewinds
    ``tick``, not ``seq``); None for a frame made by hand, not by a stepper."""

    def to_bytes(self) -> bytes:
        """Encode as a ``frame`` message."""
        s = self.state
        applied = None
        if self.applied_velocity is not None:
            applied = {"velocity": self.applied_velocity, "direction": self.applied_direction,
                       "source": self.applied_source}
        return encode("frame", {
            "sim": self.sim, "run": self.run, "seq": self.seq, "tick": self.tick,
            "time_s": self.time_s,
            "obs": s.obs, "reward": s.reward, "terminated": s.terminated,
            "truncated": s.truncated, "episode": s.episode, "episode_step": s.episode_step,
            "reset": s.reset, "uav": s.uav, "radar": s.radar, "target": s.target,
            "events": s.events, "applied": applied,
        })


def frame_from_bytes(payload: bytes) -> Frame:
    """Decode a ``frame`` message; raises :class:`ProtocolError` if it is incomplete."""
    m = decode(payload, "frame")
    applied = m.get("applied")
    if applied is not None and not isinstance(applied, dict):
        raise ProtocolError("malformed", "frame field 'applied' must be a map or nil")
    state = StepResult(
        obs=field(m, "obs", np.ndarray), reward=field(m, "reward", np.ndarray),
        terminated=field(m, "terminated", np.ndarray), truncated=field(m, "truncated", np.ndarray),
        episode=field(m, "episode", np.ndarray), episode_step=field(m, "episode_step", np.ndarray),
        reset=field(m, "reset", np.ndarray), uav=field(m, "uav", dict),
        radar=field(m, "radar", dict), target=field(m, "target", dict),
        events=field(m, "events", list))
    return Frame(
        sim=field(m, "sim", str), tick=field(m, "tick", int),
        time_s=float(field(m, "time_s", (int, float))), state=state,
        applied_velocity=None if applied is None else field(applied, "velocity", np.ndarray),
        applied_direction=None if applied is None else field(applied, "direction", np.ndarray),
        applied_source=None if applied is None else field(applied, "source", np.ndarray),
        run=field(m, "run", str), seq=_seq(m))


def _seq(m: Mapping[str, Any]) -> int:
    """A frame's ``seq``: an int >= 0."""
    seq = field(m, "seq", int)
    if seq < 0:
        raise ProtocolError("malformed", f"frame seq must be >= 0, got {seq}")
    return seq


WIRE_ORDER = (
    "obs", "reward", "terminated", "truncated", "episode", "episode_step", "reset",
    "uav.enu", "uav.lla", "uav.ecef", "uav.vel_enu", "uav.status",
    "radar.enu", "radar.lla", "radar.ecef", "radar.range_m",
    "target.enu", "target.lla", "target.ecef", "target.found")
"""A frame's arrays (dotted names) in the order the built-in engines' frames carry them:
:meth:`Frame.to_bytes` writes the state's fields in this order, each entity map in the
order its engine built it."""

ArraySpec = tuple[np.dtype, tuple[int, ...]]
"""An array's dtype and shape."""

_Placed = tuple[str | None, np.dtype, tuple[int, ...], int, int]
"""Where one array lies in a payload: its key in its entity map (None: a field of its own),
dtype, shape, and the start and stop of its data, relative to the layout's start."""

_HEAD_KEYS = ["run", "seq", "tick", "time_s"]
"""The keys that follow ``sim`` in a frame, in :meth:`Frame.to_bytes` order."""

_HEAD_BYTES = 1024
"""Most bytes the fields ``sim`` to ``time_s`` may take for :class:`FrameLayout` to read
the frame (longer ones are decoded eagerly)."""


def _array(payload: bytes, base: int, placed: _Placed) -> np.ndarray:
    """The read-only array at ``placed`` (offsets from ``base``), on a copy of its bytes,
    as the eager decoder builds it."""
    _, dtype, shape, start, stop = placed
    return np.ndarray(shape, dtype, payload[base + start:base + stop])


def _build(payload: bytes, base: int, blobs: tuple[_Placed, ...]) -> Any:
    """One state field: an array, or an entity map of arrays."""
    if blobs[0][0] is None:
        return _array(payload, base, blobs[0])
    return {placed[0]: _array(payload, base, placed) for placed in blobs}


class _BuiltOnRead:
    """A field of :class:`LazyStepResult`: built from the payload on its first read and kept
    as an instance attribute, which then hides this descriptor (reads cost nothing more)."""

    __slots__ = ("name",)

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, state: Any, owner: type | None = None) -> Any:
        """The field of ``state``, built now (this descriptor itself on the class)."""
        if state is None:
            return self
        found = state.__dict__
        payload = found.get("_payload")
        if payload is None:  # another thread built the last field just now
            return found[self.name]
        built = _build(payload, found["_base"], found["_pending"][self.name])
        value = found.setdefault(self.name, built)  # a racing thread's value wins
        if value is built:
            found["_left"] -= 1
            if not found["_left"]:
                found.pop("_payload", None)  # every field is built: the payload may go
        return value


class LazyStepResult(StepResult):
    """A :class:`StepResult` read from a frame payload by a :class:`FrameLayout`.

    Each array field, and each entity map (``uav``, ``radar``, ``target``, all its arrays
    at once), is built on its first read and kept; it reads exactly as the eagerly decoded
    one (same dtypes, shapes, values, read-only arrays, key order). ``events`` is decoded at
    once, because it is checked before the frame is handed over. The payload is kept until
    every field is built.
    """

    obs = _BuiltOnRead()
    reward = _BuiltOnRead()
    terminated = _BuiltOnRead()
    truncated = _BuiltOnRead()
    episode = _BuiltOnRead()
    episode_step = _BuiltOnRead()
    reset = _BuiltOnRead()
    uav = _BuiltOnRead()
    radar = _BuiltOnRead()
    target = _BuiltOnRead()


def _blob_pattern(prefix: bytes, fields: Mapping[str, Any], suffix: bytes
                  ) -> tuple[re.Pattern[bytes], dict[str, tuple[_Placed, ...]], int]:
    """A pattern of ``prefix``, then each field of ``fields`` (its key, then its typed blob,
    or its map of typed blobs) as :func:`~acs_bridge.schema.encode` writes them with any
    data, then ``suffix``; where each field's arrays lie in a match; the match's length.

    ``fields`` maps a key to an :data:`ArraySpec` or to a map of key to :data:`ArraySpec`.
    """
    parts, placed, literal, offset = [], {}, prefix, 0
    for name, spec in fields.items():
        literal += packed(name)
        entries = spec.items() if isinstance(spec, Mapping) else [(None, spec)]
        if isinstance(spec, Mapping):
            literal += map_header(len(spec))
        blobs = []
        for key, (dtype, shape) in entries:
            literal += (b"" if key is None else packed(key)) + blob_header(dtype, shape)
            size = math.prod(shape) * dtype.itemsize
            offset += len(literal)
            blobs.append((key, dtype, tuple(shape), offset, offset + size))
            parts.append(re.escape(literal) + b".{%d}" % size)
            offset, literal = offset + size, b""
        placed[name] = tuple(blobs)
    parts.append(re.escape(literal + suffix))
    return re.compile(b"".join(parts), re.DOTALL), placed, offset + len(literal + suffix)


def _state_fields(arrays: Mapping[str, ArraySpec]) -> dict[str, Any]:
    """The state's fields in :data:`WIRE_ORDER`: an array's spec, or an entity's map of them."""
    fields: dict[str, Any] = {}
    for name in WIRE_ORDER:
        group, _, key = name.partition(".")
        if key:
            fields.setdefault(group, {})[key] = arrays[name]
        else:
            fields[name] = arrays[name]
    return fields


class FrameLayout:
    """The bytes of a frame whose arrays have known dtypes and shapes, as
    :meth:`Frame.to_bytes` writes it: :meth:`read` finds every typed blob of such a frame by
    comparing bytes, and builds none.

    ``arrays`` maps every name of :data:`WIRE_ORDER` to its spec, ``applied`` the keys of
    ``applied`` (``velocity``, ``direction``, ``source``) to theirs.
    """

    def __init__(self, arrays: Mapping[str, ArraySpec], applied: Mapping[str, ArraySpec]
                 ) -> None:
        fields = _state_fields(arrays)
        self._head = (map_header(7 + len(fields) + 2) + packed("protocol")
                      + packed(PROTOCOL_VERSION) + packed("kind") + packed("frame")
                      + packed("sim"))
        self._no_applied = packed("applied") + packed(None)
        try:
            self._body, self._state, _ = _blob_pattern(b"", fields, packed("events"))
            self._applied, placed, self._applied_size = _blob_pattern(
                packed("applied") + map_header(len(applied)), applied, b"")
        except OverflowError:  # an array too large for a pattern: read every frame eagerly
            self._body = None
            return
        self._applied_blobs = [blobs[0] for blobs in placed.values()]

    def read(self, payload: bytes) -> Frame | None:
        """The frame in ``payload``, its arrays not built yet, or None unless ``payload`` is
        a well-formed frame of exactly this layout (then decode it eagerly: it may be valid
        in another layout, or be refused with the reason the eager decoder gives).

        The frame's fields have their msgpack types and its arrays their dtypes and shapes;
        its events are decoded but not checked.
        """
        if type(payload) is not bytes or self._body is None or not payload.startswith(
                self._head):
            return None
        try:
            return self._read(payload)
        except Exception:  # not a frame of this layout: the eager decoder says what it is
            return None

    def _read(self, payload: bytes) -> Frame | None:
        """:meth:`read`, raising where the payload is not a frame of this layout."""
        start = len(self._head)
        head, base = unpack_values(payload, start, 9, start + _HEAD_BYTES)
        sim, run, seq, tick, time_s = head[0::2]
        if (head[1::2] != _HEAD_KEYS or type(sim) is not str or type(run) is not str
                or type(seq) is not int or seq < 0 or type(tick) is not int
                or type(time_s) not in (int, float)):
            return None
        body = self._body.match(payload, base)
        if body is None:
            return None
        applied, events_stop = self._applied_at(payload)
        events = unpack_exact(payload, body.end(), events_stop)
        if type(events) is not list:
            return None
        state = LazyStepResult.__new__(LazyStepResult)
        state.__dict__.update(_pending=self._state, _payload=payload, _base=base,
                              _left=len(self._state), events=events)
        return Frame(sim, tick, float(time_s), state, *applied, run=run, seq=seq)

    def _applied_at(self, payload: bytes) -> tuple[tuple[np.ndarray | None, ...], int]:
        """The ``applied`` arrays at the end of ``payload`` (Nones for a nil ``applied``)
        and where the events before them stop; raises ValueError if neither is there."""
        end = len(payload) - self._applied_size
        if end > 0 and self._applied.fullmatch(payload, end):
            return tuple(_array(payload, end, placed) for placed in self._applied_blobs), end
        if payload.endswith(self._no_applied):
            return (None, None, None), len(payload) - len(self._no_applied)
        raise ValueError("no applied map of this layout")


@dataclass(frozen=True)
class Command:
    """The external control interface: a speed and a direction per commanded UAV."""

    agent: str
    """Name of the sending agent process (used in error reports)."""
    tick: int
    """The frame tick this command answers."""
    uavs: tuple[str, ...]
    """UAV ids commanded, M of them; columns of the arrays below."""
    velocity: np.ndarray
    """(K, M) speed in m/s, within the info's [min, max]."""
    direction: np.ndarray
    """(K, M, 3) direction in the local ENU frame; only its horizontal part counts."""

    def to_bytes(self, sim: str) -> bytes:
        """Encode as a ``command`` message for simulation ``sim``."""
        return encode("command", {
            "sim": sim, "agent": self.agent, "tick": self.tick, "uavs": list(self.uavs),
            "velocity": np.asarray(self.velocity, dtype=np.float32),
            "direction": np.asarray(self.direction, dtype=np.float32)})


def command_from_bytes(payload: bytes, n_worlds: int, sim: str | None = None) -> Command:
    """Decode a ``command`` message and check its structure (not yet its values).

    With ``sim`` given, a command addressed to another simulation is refused.
    """
    m = decode(payload, "command")
    if sim is not None and field(m, "sim", str) != sim:
        raise ProtocolError("unknown_sim", f"command is for simulation "
                            f"{short_repr(m['sim'])}, this is {sim!r}")
    uavs = field(m, "uavs", list)
    if not uavs or not all(isinstance(u, str) for u in uavs):
        raise ProtocolError("malformed", "field 'uavs' must be a non-empty list of UAV ids")
    if len(set(uavs)) != len(uavs):
        raise ProtocolError("malformed", "field 'uavs' names a UAV twice")
    shape = (n_worlds, len(uavs))
    return Command(
        agent=field(m, "agent", str), tick=field(m, "tick", int), uavs=tuple(uavs),
        velocity=array_field(m, "velocity", shape),
        direction=array_field(m, "direction", (*shape, 3)))


def error_message(sim: str, code: str, reason: str, agent: str | None,
                  tick: int | None, command_tick: int | None = None) -> bytes:
    """Encode an ``error`` message: ``tick`` is the server's, ``command_tick`` the message's."""
    return encode("error", {"sim": sim, "code": code, "reason": clip_reason(reason),
                            "agent": agent,
                            "tick": tick, "command_tick": command_tick})


def error_from_bytes(payload: bytes) -> dict[str, Any]:
    """Decode an ``error`` message into a plain dict."""
    m = decode(payload, "error")
    field(m, "sim", str)
    field(m, "code", str)
    field(m, "reason", str)
    for name, types in (("agent", (str, type(None))), ("tick", (int, type(None))),
                        ("command_tick", (int, type(None)))):
        value = m.get(name)
        if not isinstance(value, types) or isinstance(value, bool):
            raise ProtocolError("malformed", f"error field {name!r} has the wrong type")
    return m


def reset_request(seed: int | None) -> bytes:
    """Encode a ``reset`` request; ``seed`` None asks for fresh entropy."""
    return encode("reset", {"seed": seed})


def reset_seed_from_bytes(payload: bytes) -> int | None:
    """Decode a ``reset`` request and return its seed."""
    m = decode(payload, "reset")
    seed = m.get("seed")
    if seed is not None and (not isinstance(seed, int) or isinstance(seed, bool) or seed < 0):
        raise ProtocolError("bad_value", f"reset seed must be a non-negative integer, got {seed!r}")
    return seed


@dataclass(frozen=True)
class Weights:
    """A ``weights`` message: a trainer's current actor parameters (see docs/training.md)."""

    sim: str
    """Simulation id the policy flies."""
    version: int
    """Increases by one with every publication of one training run (0: the initial weights)."""
    algo: str
    """Learner that made them (``maddpg`` or ``mardpg``)."""
    arrays: dict[str, np.ndarray]
    """Parameter name -> float32 array (read-only views of the payload)."""
    noise_std: float
    """Exploration std a training agent should act with (0: deterministic)."""
    config: dict[str, Any]
    """JSON-like facts needed to rebuild the networks (the trainer sends its hyperparameters)."""
    pace_ticks: int = 0
    """A training agent answers at most this many ticks on these weights before it waits
    (briefly) for newer ones; 0: no pacing."""


def weights_to_bytes(sim: str, version: int, algo: str, arrays: dict[str, np.ndarray],
                     noise_std: float, config: dict[str, Any] | None = None,
                     pace_ticks: int = 0) -> bytes:
    """Encode a ``weights`` message; every array travels as a float32 blob."""
    if not isinstance(version, int) or isinstance(version, bool) or version < 0:
        raise ValueError(f"version must be a non-negative integer, got {version!r}")
    if not (np.isfinite(noise_std) and noise_std >= 0):
        raise ValueError(f"noise_std must be finite and >= 0, got {noise_std!r}")
    if not isinstance(pace_ticks, int) or pace_ticks < 0:
        raise ValueError(f"pace_ticks must be a non-negative integer, got {pace_ticks!r}")
    blobs = {str(name): np.ascontiguousarray(a, dtype=np.float32) for name, a in arrays.items()}
    return encode("weights", {"sim": sim, "version": version, "algo": algo,
                              "noise_std": float(noise_std), "config": dict(config or {}),
                              "pace_ticks": pace_ticks, "arrays": blobs})


def weights_from_bytes(payload: bytes) -> Weights:
    """Decode a ``weights`` message; raises :class:`ProtocolError` if it is malformed."""
    m = decode(payload, "weights")
    version = field(m, "version", int)
    if version < 0:
        raise ProtocolError("bad_value", f"weights version must be >= 0, got {version}")
    noise = float(field(m, "noise_std", (int, float)))
    if not (np.isfinite(noise) and noise >= 0):
        raise ProtocolError("bad_value", f"noise_std must be finite and >= 0, got {noise}")
    pace = m.get("pace_ticks", 0)
    if type(pace) is not int or pace < 0:
        raise ProtocolError("bad_value", f"pace_ticks must be an integer >= 0, got {pace!r}")
    arrays = field(m, "arrays", dict)
    if not arrays:
        raise ProtocolError("malformed", "weights message carries no arrays")
    for name, value in arrays.items():
        if not isinstance(name, str) or not isinstance(value, np.ndarray):
            raise ProtocolError("malformed", f"weights array {name!r} is not a typed blob")
        if value.dtype != np.float32:
            raise ProtocolError("bad_dtype", f"weights array {name!r} must be float32, "
                                f"got {value.dtype}")
        if not np.isfinite(value).all():
            raise ProtocolError("bad_value", f"weights array {name!r} is not finite")
    return Weights(sim=field(m, "sim", str), version=version, algo=field(m, "algo", str),
                   arrays=dict(arrays), noise_std=noise, config=field(m, "config", dict),
                   pace_ticks=pace)
