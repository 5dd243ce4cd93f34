"""An actor trained by another library, flown like our policies: a TorchScript file.

A peer trainer (``study.peers``: TorchRL's MAPPO and MADDPG on our PettingZoo env) exports
its deterministic actor as a TorchScript module that maps ``(..., N, D)`` float32
observations to ``(..., N, 4)`` actions in the PettingZoo env's units,
``[speed m/s, east, north, up]`` (``acs_bridge.pettingzoo_env.ACTION_FIELDS``). Its metadata
travels inside the file (``_extra_files``, :data:`META_FILE`): the format tag, the algorithm
and library versions, and the engine facts of ``agents.learn.checkpoint.meta_from_info``.

:class:`ExternalPolicy` loads such a file with torch alone (no TorchRL), checks its metadata
against the server's ``info`` as our checkpoints are checked
(``agents.learn.checkpoint.check_compatible``: agent count, observation layout, speed range)
and answers every world of a frame. Its actions become commands exactly as
``AcsParallelEnv.step`` turns them into commands (:func:`env_commands`), so the actor flies
the evaluation as it flew its training.
"""

from __future__ import annotations

import contextlib
import io
import json
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import torch

from acs_bridge.engine import EngineInfo
from acs_bridge.messages import Frame
from acs_bridge.pettingzoo_env import ACTION_FIELDS, float32_interval, keep_going
from acs_bridge.stepper import MIN_HORIZONTAL_NORM
from agents.learn.checkpoint import CheckpointError, check_compatible

FORMAT = "acs-external-actor"
"""Format tag of an exported actor's metadata."""
VERSION = 1
"""Format version this module writes and reads."""
META_FILE = "acs_actor.json"
"""Name of the metadata inside the TorchScript archive (``torch.jit.save`` extra files)."""
SUFFIX = ".ts"
"""File suffix of an exported actor (what ``acs-agent`` recognises)."""


class ExternalActorError(CheckpointError):
    """An exported actor is missing, unreadable, of another format, or does not fit."""


def is_external_actor(path: str | Path) -> bool:
    """Whether ``path`` names an exported actor (by its suffix) rather than a checkpoint."""
    return Path(path).suffix == SUFFIX


@contextlib.contextmanager
def quiet_jit() -> Iterator[None]:
    """A context hiding torch's deprecation warnings of ``torch.jit`` (torch 2.13 has them;
    TorchScript still works and needs nothing but torch to load)."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r".*torch\.jit.*",
                                category=DeprecationWarning)
        yield


def save_actor(module: torch.jit.ScriptModule, meta: dict[str, Any]) -> bytes:
    """The bytes of ``module`` with ``meta`` (JSON-like) in it, format tag added.

    Write them with ``launch.atomic.write_bytes_atomic``; :func:`load_actor` reads them back.
    """
    doc = {"format": FORMAT, "version": VERSION, **meta}
    buffer = io.BytesIO()
    with quiet_jit():
        torch.jit.save(module, buffer, _extra_files={META_FILE: json.dumps(doc, allow_nan=False)})
    return buffer.getvalue()


def load_actor(path: str | Path) -> tuple[torch.jit.ScriptModule, dict[str, Any]]:
    """The TorchScript actor in ``path`` and its metadata; :class:`ExternalActorError` when
    the file is missing, is no TorchScript archive, or carries no metadata of this format."""
    extra = {META_FILE: ""}
    try:
        with quiet_jit():
            module = torch.jit.load(str(path), map_location="cpu", _extra_files=extra)
    except (OSError, RuntimeError, ValueError) as exc:
        raise ExternalActorError(f"cannot load exported actor {path}: {exc}") from exc
    try:
        meta = json.loads(extra[META_FILE] or "null")
    except ValueError as exc:
        raise ExternalActorError(f"{path}: its metadata is not JSON: {exc}") from exc
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise ExternalActorError(f"{path} is a TorchScript file but no exported actor "
                                 f"(no {META_FILE} of format {FORMAT!r})")
    if meta.get("version") != VERSION:
        raise ExternalActorError(f"{path}: exported actor format version "
                                 f"{meta.get('version')}, this build reads {VERSION}")
    return module.eval(), meta


def check_fits(meta: dict[str, Any], info: EngineInfo, path: str | Path = "actor") -> None:
    """Raise :class:`ExternalActorError` unless the actor of ``meta`` fits ``info``: agent
    count, observation layout and speed range (as for checkpoints), and its action fields."""
    try:
        check_compatible(meta, info)
    except CheckpointError as exc:   # "checkpoint does not fit this engine: <problems>"
        problems = str(exc).partition(": ")[2]
        raise ExternalActorError(f"exported actor {path} does not fit this engine: "
                                 f"{problems}") from exc
    fields = tuple(meta.get("action_fields", ()))
    if fields != ACTION_FIELDS:
        raise ExternalActorError(f"{path}: actions are {list(fields)}, this gateway's "
                                 f"PettingZoo env takes {list(ACTION_FIELDS)}")


def env_commands(actions: np.ndarray, frame: Frame, v_min: float, v_max: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(K, N, 4) PettingZoo actions -> (K, N) speeds and (K, N, 3) directions, the way
    ``AcsParallelEnv.step`` makes them: the speed clipped to the float32 interval inside
    ``[v_min, v_max]``, the direction clipped to [-1, 1], and a direction with no horizontal
    part replaced by the UAV's current heading (from ``frame``'s truth)."""
    actions = np.asarray(actions, dtype=np.float64)
    low, high = float32_interval(v_min, v_max)
    speed = np.clip(actions[..., 0], low, high)
    direction = np.clip(actions[..., 1:], -1.0, 1.0)
    flat = np.hypot(direction[..., 0], direction[..., 1]) < MIN_HORIZONTAL_NORM
    if flat.any():
        _, heading = keep_going(frame, low, high)
        direction = np.where(flat[..., None], heading, direction)
    return speed, direction


class ExternalPolicy:
    """An exported actor answering frames of K worlds, deterministically (module doc)."""

    def __init__(self, actor: torch.jit.ScriptModule, meta: dict[str, Any],
                 info: EngineInfo) -> None:
        self.actor, self.meta = actor, meta
        self.v_min, self.v_max = info.v_min, info.v_max
        self.shape = (info.n_agents, info.obs_size)
        """What one world's observations look like, (N, D)."""

    @classmethod
    def from_file(cls, path: str | Path, info: EngineInfo) -> ExternalPolicy:
        """Load ``path`` and check that it fits ``info`` (:class:`ExternalActorError`)."""
        actor, meta = load_actor(path)
        check_fits(meta, info, path)
        return cls(actor, meta, info)

    @property
    def algo(self) -> str:
        """The algorithm and library that trained the actor, e.g. ``torchrl mappo``."""
        return f"{self.meta.get('library', '?')} {self.meta.get('algo', '?')}"

    def actions(self, obs: np.ndarray) -> np.ndarray:
        """(K, N, D) observations -> (K, N, 4) actions in the env's units (float32)."""
        obs = np.asarray(obs, dtype=np.float32)
        if obs.shape[1:] != self.shape:
            raise ValueError(f"observations of shape {obs.shape[1:]} per world, the actor "
                             f"takes {self.shape}")
        with torch.no_grad():
            out = self.actor(torch.from_numpy(np.ascontiguousarray(obs)))
        actions = out.numpy()
        if actions.shape != (*obs.shape[:2], len(ACTION_FIELDS)):
            raise ValueError(f"the actor returned actions of shape {actions.shape}, expected "
                             f"{(*obs.shape[:2], len(ACTION_FIELDS))}")
        return actions

    def act_frame(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        """(K, N) speeds and (K, N, 3) ENU directions answering ``frame``."""
        return env_commands(self.actions(frame.state.obs), frame, self.v_min, self.v_max)
