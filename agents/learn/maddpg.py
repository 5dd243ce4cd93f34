"""MADDPG (paper, IV-D): feed-forward actors, centralised critics, Gaussian exploration.

:class:`MADDPG` is the :class:`~agents.learn.base.ActorCriticLearner` with one
:class:`~agents.learn.networks.Actor` per agent (batched:
:class:`~agents.learn.batched.BatchedActor`; one shared by all with ``share_params``): it
has no actor state (the empty state of
:mod:`agents.learn.learner` passes through ``act`` untouched), learns from single
transitions of a :class:`~agents.learn.replay.ReplayBuffer`, and ``act`` takes observations
with any leading batch shape. Registered as ``maddpg`` in :mod:`agents.learn.registry`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from agents.learn.action_map import ACTION_SIZE, canonical
from agents.learn.base import ActorCriticLearner
from agents.learn.batched import BatchedActor
from agents.learn.hparams import Hyperparameters
from agents.learn.learner import ActorState
from agents.learn.replay import ReplayBuffer, TransitionBatch
from agents.learn.updates import add_noise


class MADDPG(ActorCriticLearner):
    """MADDPG: feed-forward actors, centralised critics, updates on single transitions."""

    algo = "maddpg"

    def _make_actors(self, groups: int, shared: bool) -> BatchedActor:
        return BatchedActor(groups, self.n_agents, self.actor_input_size, ACTION_SIZE,
                            self.hparams.hidden, shared)

    @property
    def samples_per_update(self) -> int:
        """Transitions per update: ``batch_size``."""
        return self.hparams.batch_size

    @torch.no_grad()
    def act(self, obs: np.ndarray, state: ActorState, noise_std: float = 0.0,
            rng: np.random.Generator | None = None) -> tuple[np.ndarray, ActorState]:
        """(..., N, D) observations -> (..., N, 3) float32 actions in [-1, 1], and ``state``
        unchanged (feed-forward actors have none).

        With ``noise_std`` > 0, Gaussian noise of that std from ``rng`` is added and the
        result clipped (``Hyperparameters.exploration_std`` gives the scheduled value).
        """
        obs = np.asarray(obs, np.float32)
        self._check_obs(obs)
        x = self._tensor(obs).movedim(-2, 0)                  # (N, ..., D)
        actions = torch.tanh(self._policy_pre(self.actors, x)).movedim(0, -2)
        return add_noise(actions.numpy(force=True), noise_std, rng), state

    def _policy_pre(self, actors: BatchedActor, obs: torch.Tensor) -> torch.Tensor:
        """(N, ..., A) pre-activations of ``actors`` at (N, ..., D) observations, the
        direction in east/north (the actors' view applied)."""
        return self._actor_out(actors.preactivation(self._actor_in(obs)), obs)

    def observe(self, obs: np.ndarray, state: ActorState) -> ActorState:
        """``state`` unchanged: seeing observations changes nothing in a feed-forward actor."""
        return state

    def make_replay(self, n_worlds: int) -> ReplayBuffer:
        """A transition ring of ``buffer_size`` (worlds need no ring of their own)."""
        return ReplayBuffer(self.hparams.buffer_size, self.n_agents, self.obs_size)

    def update(self, batch: TransitionBatch) -> dict[str, float]:
        """One update on B transitions; returns ``critic_loss``/``actor_loss`` (mean and per
        agent, ``critic_loss_0``...)."""
        obs, next_obs = self._tensor(batch.obs), self._tensor(batch.next_obs)
        with torch.no_grad():
            next_actions = canonical(torch.tanh(self._policy_pre(
                self.target_actors, next_obs.transpose(0, 1))))
        return self._update_agents(
            obs, self._tensor(batch.actions), self._tensor(batch.rewards), next_obs,
            self._tensor(batch.terminated), next_actions.transpose(0, 1), None,
            self._policy_pre(self.actors, obs.transpose(0, 1)),
            None if batch.demo is None else self._tensor(batch.demo),
            None if batch.teacher is None else (self._tensor(batch.teacher),
                                                self._tensor(batch.teacher_mask)))


def make_learner(hparams: Hyperparameters, n_agents: int, obs_size: int,
                 device: str | torch.device = "cpu", observation: Any = None) -> MADDPG:
    """A MADDPG learner freshly initialised from ``hparams.seed`` (registry entry point);
    ``observation`` is the layout the ``ego`` view needs."""
    return MADDPG(n_agents, obs_size, hparams, device, observation)
