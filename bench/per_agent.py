"""The learners' update as a loop over agents: one module and one Adam per network.

This is how MADDPG's and fast-MARDPG's updates ran before their networks were batched
(:mod:`agents.learn.batched`): for agent after agent, the critic's step
(:func:`~agents.learn.updates.critic_update`) and then the actor's
(:func:`~agents.learn.updates.actor_update`), each on that agent's own
:mod:`agents.learn.networks` module, then every target smoothed. Kept as the baseline that
``python -m bench.update_bench`` times the batched update against and that
``tests/test_batched_update.py`` checks it with: built from a learner's state (its
per-agent checkpoint layout), a :class:`PerAgentLoop` and the learner start from the same
weights and optimiser states, and the same batches must move both alike.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from torch import nn

from agents.learn.action_map import canonical
from agents.learn.base import NETWORKS, ActorCriticLearner
from agents.learn.mardpg import loss_steps
from agents.learn.networks import Critic, unpack_state
from agents.learn.replay import SequenceBatch, TransitionBatch
from agents.learn.updates import (
    CloningTerm,
    actor_update,
    critic_update,
    soft_update,
    td_target,
)


class PerAgentLoop:
    """A learner's networks as N per-agent modules, updated agent after agent."""

    def __init__(self, learner: ActorCriticLearner) -> None:
        if learner.groups != learner.n_agents:
            raise ValueError("shared parameters have no per-agent loop")
        self.learner, self.hparams = learner, learner.hparams
        state = learner.state_dict()
        self.nets = {key: nn.ModuleList(getattr(learner, key).agent(i)
                                        for i in range(learner.n_agents))
                     for key in NETWORKS}
        for key in ("target_actors", "target_critics"):
            self.nets[key].requires_grad_(False)
        self.actor_opts = [torch.optim.Adam(a.parameters(), lr=self.hparams.lr_actor)
                           for a in self.nets["actors"]]
        self.critic_opts = [torch.optim.Adam(c.parameters(), lr=self.hparams.lr_critic)
                            for c in self.nets["critics"]]
        for opts, key in ((self.actor_opts, "actor_opts"), (self.critic_opts, "critic_opts")):
            for opt, saved in zip(opts, state[key], strict=True):
                opt.load_state_dict(saved)
        self.updates = learner.updates

    def state_dict(self) -> dict[str, Any]:
        """The learner's :meth:`~agents.learn.base.ActorCriticLearner.state_dict` layout."""
        state: dict[str, Any] = {key: [m.state_dict() for m in self.nets[key]]
                                 for key in NETWORKS}
        state["actor_opts"] = [o.state_dict() for o in self.actor_opts]
        state["critic_opts"] = [o.state_dict() for o in self.critic_opts]
        state["updates"] = self.updates
        return state

    def update(self, batch: TransitionBatch | SequenceBatch) -> dict[str, float]:
        """One update of the learner's algorithm on ``batch``, agent after agent."""
        if isinstance(batch, SequenceBatch):
            return self._mardpg_update(batch)
        return self._maddpg_update(batch)

    def _maddpg_update(self, batch: TransitionBatch) -> dict[str, float]:
        tensor = self.learner._tensor
        actors, targets = self.nets["actors"], self.nets["target_actors"]
        obs, next_obs = tensor(batch.obs), tensor(batch.next_obs)
        with torch.no_grad():
            next_actions = canonical(torch.stack(
                [a(next_obs[:, i]) for i, a in enumerate(targets)], dim=1))
        return self._update_agents(
            obs, tensor(batch.actions), tensor(batch.rewards), next_obs,
            tensor(batch.terminated), next_actions, None,
            lambda i: actors[i].preactivation(obs[:, i]),
            None if batch.demo is None else tensor(batch.demo))

    def _mardpg_update(self, batch: SequenceBatch) -> dict[str, float]:
        tensor, device = self.learner._tensor, self.learner.device
        window, step, weights = loss_steps(batch.loss_mask)
        window, step = window.to(device), step.to(device)
        mask = None if weights is None else tensor(weights)

        def unrolled(actors: nn.ModuleList, obs: np.ndarray,
                     state: np.ndarray) -> list[torch.Tensor]:
            x, h = tensor(obs), tensor(state)
            return [a.features(x[:, :, i], unpack_state(h[:, i]))[0][window, step]
                    for i, a in enumerate(actors)]

        with torch.no_grad():
            next_memory = unrolled(self.nets["target_actors"], batch.next_obs,
                                   batch.next_hidden)
            next_actions = canonical(torch.tanh(torch.stack(
                [a.head(m) for a, m in zip(self.nets["target_actors"], next_memory,
                                           strict=True)], dim=1)))
        memory = unrolled(self.nets["actors"], batch.obs, batch.hidden)

        def rows(array: np.ndarray) -> torch.Tensor:
            return tensor(array)[window, step]

        def seen(obs: torch.Tensor, mem: list[torch.Tensor]) -> torch.Tensor:
            return torch.cat([obs, torch.stack(mem, dim=1).detach()], dim=-1)

        return self._update_agents(
            seen(rows(batch.obs), memory), rows(batch.actions), rows(batch.rewards),
            seen(rows(batch.next_obs), next_memory), rows(batch.terminated), next_actions,
            mask, lambda i: self.nets["actors"][i].head(memory[i]))

    def _update_agents(self, obs: torch.Tensor, actions: torch.Tensor, rewards: torch.Tensor,
                       next_obs: torch.Tensor, terminated: torch.Tensor,
                       next_actions: torch.Tensor, mask: torch.Tensor | None,
                       policy_pre: Callable[[int], torch.Tensor],
                       demo: torch.Tensor | None = None) -> dict[str, float]:
        """Algorithm 1, lines 14-30, agent after agent; ``policy_pre(i)`` -> (M, A)."""
        hp, losses = self.hparams, {}
        critics: list[Critic] = list(self.nets["critics"])
        actions = canonical(actions)
        cloning = (CloningTerm(demo, hp.bc_weight, hp.bc_q_filter)
                   if hp.bc_weight > 0 and demo is not None else None)
        for i in range(len(critics)):
            with torch.no_grad():
                next_q = self.nets["target_critics"][i](next_obs, next_actions)
            target = td_target(rewards[:, i], terminated, next_q, hp.gamma)
            losses[f"critic_loss_{i}"] = critic_update(
                critics[i], self.critic_opts[i], obs, actions, target, mask, hp.grad_clip)
            losses[f"actor_loss_{i}"] = actor_update(
                critics[i], self.actor_opts[i], obs, actions, i, policy_pre(i), mask,
                hp.action_reg, hp.grad_clip, cloning)
        for nets, targets in (("actors", "target_actors"), ("critics", "target_critics")):
            for net, tgt in zip(self.nets[nets], self.nets[targets], strict=True):
                soft_update(tgt, net, hp.tau)
        self.updates += 1
        for kind in ("critic_loss", "actor_loss"):
            losses[kind] = float(np.mean([losses[f"{kind}_{i}"] for i in range(len(critics))]))
        return losses

