"""A learned policy flying K worlds: actors from a checkpoint or a ``weights`` message.

:class:`LearnedPolicy` turns each frame into a command with the actors of any learner
(the :class:`~agents.learn.learner.Learner` protocol): deterministic by default, with
Gaussian exploration of ``noise_std`` from its own ``np.random.Generator`` otherwise. It
carries the learner's actor state per world and agent (LSTM states for fast-MARDPG, empty
for feed-forward learners) and zeroes it where ``frame.state.reset`` (an episode started).
New actor weights are swapped in between ticks with :meth:`LearnedPolicy.load_weights`; the
states are kept (the next episode start resets them, as in training).

Actor parameters travel as ``{"<agent>.<parameter>": float32 array}``
(``Learner.actor_arrays``), with ``config`` = :func:`weights_config` saying how to rebuild them
and how the trainer's agent flies them (:class:`~agents.learn.flight.FlightOptions`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from acs_bridge.engine import EngineInfo
from acs_bridge.messages import Frame, Weights
from agents.learn.action_map import to_command
from agents.learn.checkpoint import (
    check_compatible,
    learner_layout,
    load_checkpoint,
    read_settings,
)
from agents.learn.flight import FlightOptions
from agents.learn.learner import ActorState, Learner
from agents.learn.registry import make_learner


def weights_config(learner: Learner, flight: FlightOptions | None = None) -> dict[str, Any]:
    """What a receiver needs to rebuild the actors and fly them: hyperparameters, agents,
    obs size, and the flight options (``flight``, only when one is set)."""
    config: dict[str, Any] = {"hparams": learner.hparams.to_dict()}
    if flight is not None and flight.to_dict():
        config["flight"] = flight.to_dict()
    if learner.hparams.actor_features != "raw":   # the view is built from the layout
        config["observation"] = [{"name": n, "size": s, "unit": u}
                                 for n, s, u in learner.observation]
    return {**config, "n_agents": learner.n_agents, "obs_size": learner.obs_size}


def _check_meta_fits(learner: Learner, info: EngineInfo) -> None:
    if (learner.n_agents, learner.obs_size) != (info.n_agents, info.obs_size):
        raise ValueError(f"policy is for {learner.n_agents} agents with {learner.obs_size} "
                         f"observations, engine has {info.n_agents} and {info.obs_size}")


class LearnedPolicy:
    """Actors of one learner answering frames of K worlds (see the module doc)."""

    def __init__(self, learner: Learner, info: EngineInfo, noise_std: float = 0.0,
                 rng: np.random.Generator | None = None, version: int = -1,
                 flight: FlightOptions | None = None) -> None:
        _check_meta_fits(learner, info)
        self.flight = flight or FlightOptions()
        """How the policy flew while it was trained (``agents.pilots.options`` flies it so
        unless told otherwise)."""
        self.learner, self.v_min, self.v_max = learner, info.v_min, info.v_max
        """Speed range the actions map onto (the engine's, or the trained one when clamped)."""
        self.engine_speed = (info.v_min, info.v_max)
        """Speeds sent are clipped into this, the engine's range."""
        self.noise_std = noise_std
        self.rng = rng if rng is not None else np.random.default_rng()
        self.version = version
        """Version of the weights in use (-1: from a checkpoint, not from a message)."""
        self.state: ActorState | None = None
        """The learner's actor state of every world (None until the first frame)."""

    @classmethod
    def from_checkpoint(cls, path: str | Path, info: EngineInfo, clamp_speed: bool = False,
                        **kwargs: Any) -> LearnedPolicy:
        """Load a checkpoint's actors after checking it fits ``info`` (``CheckpointError``).

        With ``clamp_speed`` an engine with another speed range is accepted: the policy's
        speeds keep the meaning it learned (the trained range) and are clipped into the
        engine's, which is how "the same commands" reach a different airframe.
        """
        ckpt = load_checkpoint(path)
        check_compatible(ckpt.meta, info, any_speed_range=clamp_speed)
        policy = cls(ckpt.learner, info, flight=ckpt.flight, **kwargs)
        if clamp_speed:
            policy.v_min, policy.v_max = float(ckpt.meta["v_min"]), float(ckpt.meta["v_max"])
        return policy

    @classmethod
    def from_weights(cls, weights: Weights, info: EngineInfo, **kwargs: Any) -> LearnedPolicy:
        """Build the actors a ``weights`` message describes (``ValueError`` if unfit)."""
        config = weights.config
        try:
            hparams, flight = read_settings(config)
            learner = make_learner(hparams, int(config["n_agents"]), int(config["obs_size"]),
                                   observation=learner_layout(hparams, config))
        except (KeyError, TypeError) as e:
            raise ValueError(f"weights config lacks what builds the actors: {e}") from e
        policy = cls(learner, info, flight=flight, **kwargs)
        policy.load_weights(weights)
        return policy

    def load_weights(self, weights: Weights) -> None:
        """Swap in the actors of a ``weights`` message (same algo and shapes)."""
        if weights.algo != self.learner.algo:
            raise ValueError(f"weights are for {weights.algo!r}, policy is "
                             f"{self.learner.algo!r}")
        self.learner.load_actor_arrays(weights.arrays)
        self.version = weights.version

    def forget(self) -> None:
        """Drop the actor states (a new run began: its worlds are not the old ones)."""
        self.state = None

    def actions(self, frame: Frame) -> np.ndarray:
        """(K, N, 3) actions for ``frame`` (steps the actor states, e.g. LSTM states)."""
        obs = np.array(frame.state.obs, np.float32)   # writable: torch warns on views
        if self.state is None or self.state.shape[0] != obs.shape[0]:
            self.state = self.learner.initial_state(obs.shape[0])
        state = self.learner.reset_state(self.state, frame.state.reset)
        actions, self.state = self.learner.act(obs, state, self.noise_std, self.rng)
        return actions

    def act_frame(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        """(K, N) speeds and (K, N, 3) ENU directions answering ``frame``."""
        speed, direction = to_command(self.actions(frame), self.v_min, self.v_max)
        return np.clip(speed, *self.engine_speed), direction
