"""Typed views of the protocol's messages and their conversion to and from wire bytes.

``schema`` does the bytes; this module says which fields each message holds. Arrays are
decoded into read-only numpy arrays; :mod:`acs_bridge.frame_layout` reads a frame of known
array shapes without building them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from dataclasses import field as dataclass_field
from typing import Any

import numpy as np

from acs_bridge.engine import EngineInfo, ObservationField, StepResult
from acs_bridge.limits import Limits
from acs_bridge.schema import (
    ProtocolError,
    array_field,
    clip_reason,
    decode,
    encode,
    field,
    short_repr,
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
                  tick: int | None, command_tick: int | None = None,
                  sender: str | None = None) -> bytes:
    """Encode an ``error`` message: ``tick`` is the server's, ``command_tick`` the message's,
    ``sender`` the Zenoh id of the session the refused command said it came from."""
    return encode("error", {"sim": sim, "code": code, "reason": clip_reason(reason),
                            "agent": agent, "tick": tick, "command_tick": command_tick,
                            "sender": sender})


def error_from_bytes(payload: bytes) -> dict[str, Any]:
    """Decode an ``error`` message into a plain dict."""
    m = decode(payload, "error")
    field(m, "sim", str)
    field(m, "code", str)
    field(m, "reason", str)
    for name, types in (("agent", (str, type(None))), ("tick", (int, type(None))),
                        ("command_tick", (int, type(None))), ("sender", (str, type(None)))):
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
