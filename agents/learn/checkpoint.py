"""Checkpoints of a learner, written atomically, with their hyperparameters and engine facts.

``save_checkpoint(path, learner, hparams, meta)`` writes two files:

- ``path`` (e.g. ``runs/wargame/policy.pt``): a ``torch.save`` archive holding the format tag
  and version, the architecture (algo, agents, observation and action sizes), the
  hyperparameters, the flight options the policy was trained with (``flight``, only when one
  is set: :class:`~agents.learn.flight.FlightOptions`), ``meta`` and the learner's full state
  (``Learner.state_dict``: weights, targets, optimisers).
  It is the authoritative file; loading needs nothing else. A checkpoint written before the
  flight options had a ``flight`` of their own carries them among its hyperparameters; they
  are read from there (:func:`~agents.learn.flight.split_flight`).
- ``path + ".json"`` (``policy.pt.json``): the same format, architecture, hyperparameters and
  ``meta`` as JSON, plus the SHA-256 of the weights file, for people and tools without torch.

Each file is written to a temporary file in the same directory, flushed and fsynced, then
moved over the old one with ``os.replace`` (atomic on POSIX) and the directory fsynced, so a
crash at any point leaves either the previous file or the new one, never a torn one. The new
sidecar goes first, to ``path + ".json.next"``, then the weights, then the sidecar is renamed
into place: at every instant one of the two sidecars describes the weights on disk.

Loading verifies the weights' SHA-256 against the sidecar (:func:`verify_digest`): a file
whose bytes changed (a flipped bit, a copy over it without its sidecar) is refused with a
:class:`CheckpointError` naming both digests. A checkpoint with no sidecar at all still loads,
with a warning (the weights file is self-describing, so copying it alone stays possible).

``meta`` is JSON-like and says what the policy was trained against; :func:`meta_from_info`
builds it from an ``EngineInfo`` (agent ids, observation layout, ``v_min``/``v_max``, ...)
and :func:`check_compatible` compares it with the engine an agent is about to fly. A trainer
may add its own keys (counters, wall time, command line).

:func:`load_checkpoint` raises :class:`CheckpointError` with a clear message when the file is
missing, truncated or corrupt, of another format or version, or does not fit its architecture.
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
import io
import json
import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from acs_bridge.engine import EngineInfo
from agents.learn.flight import FlightOptions, split_flight
from agents.learn.hparams import Hyperparameters
from agents.learn.learner import Learner
from agents.learn.registry import make_learner
from launch.atomic import replace_atomic, write_bytes_atomic

log = logging.getLogger("acs.checkpoint")

FORMAT = "acs-agents-checkpoint"
"""Format tag inside every checkpoint and sidecar."""
VERSION = 1
"""Checkpoint format version this module writes and reads."""


class CheckpointError(Exception):
    """A checkpoint is missing, unreadable, or does not fit."""


@dataclass
class Checkpoint:
    """A loaded checkpoint."""

    learner: Learner
    """The learner, weights, targets, optimisers and update count restored."""
    hparams: Hyperparameters
    """The hyperparameters it was trained with."""
    flight: FlightOptions
    """How its policy flew while it was trained (decision interval, shield, homing)."""
    meta: dict[str, Any]
    """What it was trained against (see :func:`meta_from_info`) plus the trainer's keys."""
    path: Path
    """Where it was read from."""


def sidecar_path(path: str | os.PathLike[str]) -> Path:
    """The JSON sidecar next to checkpoint ``path``: ``path`` + ``.json``."""
    p = Path(path)
    return p.with_name(p.name + ".json")


def staged_sidecar_path(path: str | os.PathLike[str]) -> Path:
    """The next sidecar, written before the weights it describes: ``path`` + ``.json.next``."""
    p = Path(path)
    return p.with_name(p.name + ".json.next")


def meta_from_info(info: EngineInfo) -> dict[str, Any]:
    """The engine facts a policy depends on, JSON-like, for a checkpoint's ``meta``."""
    return {
        "engine": info.engine, "scenario": info.scenario, "agents": list(info.agents),
        "obs_size": info.obs_size, "v_min": info.v_min, "v_max": info.v_max,
        "dt": info.dt, "max_steps": info.max_steps,
        "observation": [{"name": f.name, "size": f.size, "unit": f.unit}
                        for f in info.observation],
    }


def check_compatible(meta: dict[str, Any], info: EngineInfo,
                     any_speed_range: bool = False) -> None:
    """Raise :class:`CheckpointError` unless ``info`` matches the agent count, observation
    layout (field names and sizes) and speed range recorded in ``meta`` (the speed range is
    not compared with ``any_speed_range``).

    Agent ids, scenario and units are not compared: the same policy may fly renamed UAVs.
    """
    problems = []
    agents = meta.get("agents")
    if agents is None or len(agents) != info.n_agents:
        problems.append(f"trained for {None if agents is None else len(agents)} agents, "
                        f"engine has {info.n_agents}")
    trained = [(f.get("name"), f.get("size")) for f in meta.get("observation", [])]
    now = [(f.name, f.size) for f in info.observation]
    if trained != now:
        problems.append(f"observation layout differs: trained {trained}, engine {now}")
    if not any_speed_range and (meta.get("v_min"), meta.get("v_max")) != (info.v_min,
                                                                            info.v_max):
        problems.append(f"speed range differs: trained [{meta.get('v_min')}, "
                        f"{meta.get('v_max')}] m/s, engine [{info.v_min}, {info.v_max}]")
    if problems:
        raise CheckpointError("checkpoint does not fit this engine: " + "; ".join(problems))


def _architecture(learner: Learner) -> dict[str, Any]:
    return {"algo": learner.algo, "n_agents": learner.n_agents,
            "obs_size": learner.obs_size, "action_size": learner.action_size}


def save_checkpoint(path: str | os.PathLike[str], learner: Learner,
                    hparams: Hyperparameters, meta: dict[str, Any],
                    flight: FlightOptions | None = None) -> Path:
    """Write ``learner`` with ``hparams``, ``flight`` and ``meta`` to ``path`` atomically, plus
    the JSON sidecar; returns the path. ``meta`` must be JSON-serialisable (checked first)."""
    path = Path(path)
    if hparams.algo != learner.algo:
        raise ValueError(f"hparams.algo {hparams.algo!r} but learner is {learner.algo!r}")
    header = {"format": FORMAT, "version": VERSION, "architecture": _architecture(learner),
              "hparams": hparams.to_dict()}
    if flight is not None and flight.to_dict():
        header["flight"] = flight.to_dict()
    header["meta"] = meta
    try:
        json.dumps(header, allow_nan=False)
    except (TypeError, ValueError) as e:
        raise ValueError(f"checkpoint meta must be JSON-serialisable: {e}") from e
    buffer = io.BytesIO()
    torch.save({**header, "learner": _on_host(learner.state_dict())}, buffer)
    weights = buffer.getvalue()
    path.parent.mkdir(parents=True, exist_ok=True)
    sidecar = {**header, "weights": path.name, "sha256": hashlib.sha256(weights).hexdigest()}
    staged = staged_sidecar_path(path)
    write_bytes_atomic(staged, (json.dumps(sidecar, indent=2) + "\n").encode())
    write_bytes_atomic(path, weights)
    replace_atomic(staged, sidecar_path(path))
    return path


def _on_host(value: Any) -> Any:
    """``value`` (nested dicts and lists) with every tensor in host memory, so a checkpoint
    of a learner trained on a GPU loads anywhere (tensors already there are kept as is)."""
    if isinstance(value, torch.Tensor):
        return value.to("cpu")
    if isinstance(value, dict):
        out = copy.copy(value)   # its type and attributes (a state dict's _metadata) kept
        for key, item in value.items():
            out[key] = _on_host(item)
        return out
    if isinstance(value, list):
        return [_on_host(v) for v in value]
    return value


def _recorded_digest(side: Path) -> str | None:
    """The ``sha256`` a sidecar records; None if there is no sidecar."""
    if not side.exists():
        return None
    try:
        return str(json.loads(side.read_text())["sha256"])
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise CheckpointError(f"the sidecar {side} is unreadable ({type(e).__name__}: {e})"
                              ) from e


def verify_digest(path: str | os.PathLike[str], data: bytes | None = None) -> None:
    """Check the checkpoint's bytes (``data``, read from ``path`` if not given) against the
    SHA-256 its sidecar records; raise :class:`CheckpointError` if they differ or the sidecar
    is unreadable.

    A save interrupted between the weights and the final rename of the sidecar leaves the
    staged sidecar (:func:`staged_sidecar_path`) describing the weights: they pass. A
    checkpoint without any sidecar passes with a warning on the ``acs.checkpoint`` logger (the
    weights file describes itself; older tools copied it alone).
    """
    path = Path(path)
    actual = hashlib.sha256(path.read_bytes() if data is None else data).hexdigest()
    side = sidecar_path(path)
    recorded = _recorded_digest(side)
    if recorded == actual:
        return
    staged = staged_sidecar_path(path)
    with contextlib.suppress(CheckpointError):
        if _recorded_digest(staged) == actual:
            log.warning("%s: its last save was interrupted; %s describes it", path, staged.name)
            return
    if recorded is None:
        log.warning("%s has no sidecar %s: its SHA-256 cannot be checked", path, side.name)
        return
    raise CheckpointError(
        f"{path} is corrupt or was modified: its SHA-256 is {actual[:16]}..., its sidecar "
        f"{side.name} records {recorded[:16]}... (bytes changed on disk, or the file was "
        "replaced without its sidecar); retrain, or restore both files")


def _read(path: Path, data: bytes, map_location: str | torch.device) -> dict[str, Any]:
    try:
        payload = torch.load(io.BytesIO(data), map_location=map_location, weights_only=True)
    except Exception as e:
        raise CheckpointError(f"{path} is not a readable checkpoint (truncated or corrupt): "
                              f"{type(e).__name__}: {e}") from e
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not an {FORMAT} file")
    if payload.get("version") != VERSION:
        raise CheckpointError(f"{path} has format version {payload.get('version')!r}; "
                              f"this code reads version {VERSION}")
    return payload


def load_checkpoint(path: str | os.PathLike[str],
                    map_location: str | torch.device = "cpu") -> Checkpoint:
    """Read a checkpoint written by :func:`save_checkpoint` and rebuild its learner.

    Raises :class:`CheckpointError` if the file is missing, truncated or corrupt, of another
    format or version, or its hyperparameters or weights do not fit, or if its bytes differ
    from the SHA-256 its sidecar records (:func:`verify_digest`).
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"no checkpoint at {path}")
    data = path.read_bytes()
    payload = _read(path, data, map_location)
    try:
        hparams, flight = read_settings(payload)
        arch = payload["architecture"]
        if arch["algo"] != hparams.algo:
            raise ValueError(f"architecture algo {arch['algo']!r} vs hparams {hparams.algo!r}")
        learner = make_learner(hparams, int(arch["n_agents"]), int(arch["obs_size"]),
                               map_location, observation=learner_layout(hparams, payload))
        learner.load_state_dict(payload["learner"])
    except (KeyError, TypeError, ValueError) as e:
        raise CheckpointError(f"{path} does not fit this code: {e}") from e
    verify_digest(path, data)
    return Checkpoint(learner=learner, hparams=hparams, flight=flight,
                      meta=dict(payload["meta"]), path=path)


def learner_layout(hparams: Hyperparameters, payload: dict[str, Any]) -> Any:
    """The observation layout a learner of ``hparams`` needs from a checkpoint's (or weights
    config's) ``meta``/``observation``: None for the raw view, which needs none."""
    if hparams.actor_features == "raw":
        return None
    layout = payload.get("observation") or payload.get("meta", {}).get("observation")
    if not layout:
        raise ValueError(f"actor_features {hparams.actor_features!r} needs the observation "
                         "layout, which this file does not record")
    return layout


def read_settings(payload: dict[str, Any]) -> tuple[Hyperparameters, FlightOptions]:
    """The hyperparameters and flight options of a checkpoint's (or sidecar's, or weights
    config's) ``hparams`` and ``flight`` entries; flight options saved among the
    hyperparameters (before they had an entry of their own) are read from there."""
    rest, legacy = split_flight(payload["hparams"])
    flight = {**legacy, **payload.get("flight", {})}
    return Hyperparameters.from_dict(rest), FlightOptions.from_dict(flight, saved=True)
