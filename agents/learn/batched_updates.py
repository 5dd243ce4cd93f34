"""The update rules of :mod:`agents.learn.updates` for all N agents' networks in one step.

:func:`critic_step` and :func:`actor_step` are :func:`~agents.learn.updates.critic_update`
(eq. 5) and :func:`~agents.learn.updates.actor_update` (eq. 6) of every agent at once, on the
batched networks of :mod:`agents.learn.batched`: one forward, one backward and one optimiser
step for the N critics (or actors). Each agent's loss is the per-agent rule's, and with one
network per agent the step minimises their sum, whose gradient in agent i's weights is the
gradient of agent i's loss alone; the global-norm clipping is per network
(:func:`clip_grad_norms`), so each agent's network moves as its own update moved it. With one
network shared by all agents the step minimises the mean of the N losses: N times the data
of one agent's update, at the scale of one.

Both return the (N,) per-agent losses as a tensor, on the networks' device: a learner reads
them once per update.
"""

from __future__ import annotations

import torch

from agents.learn.action_map import canonical
from agents.learn.batched import Batched, BatchedCritic
from agents.learn.updates import CloningTerm, _frozen, cloning_loss


def masked_means(values: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    """(N, M) per-agent values -> (N,) means over M, weighted by the (M,) ``mask``."""
    if mask is None:
        return values.mean(dim=-1)
    return (values * mask).sum(dim=-1) / mask.sum().clamp_min(1.0)


def clip_grad_norms(module: Batched, max_norm: float) -> None:
    """Scale each group's gradients so that their global norm is at most ``max_norm``
    (``torch.nn.utils.clip_grad_norm_`` of each group's network, all at once)."""
    grads = [p.grad for p in module.parameters() if p.grad is not None]
    if not grads:
        return
    groups = module.groups
    norms = torch.stack([torch.linalg.vector_norm(g.reshape(groups, -1), dim=1)
                         for g in grads], dim=1)                          # (G, parameters)
    total = torch.linalg.vector_norm(norms, dim=1)
    scale = (max_norm / (total + 1e-6)).clamp(max=1.0)
    for g in grads:
        g.mul_(scale.reshape(groups, *(1,) * (g.dim() - 1)))


def _step(module: Batched, optimizer: torch.optim.Optimizer, losses: torch.Tensor,
          grad_clip: float) -> None:
    """Zero, backpropagate the sum of the groups' losses (each group's the mean of its
    agents'), clip per group (if > 0) and step."""
    optimizer.zero_grad(set_to_none=True)
    (losses.sum() / (module.n_agents // module.groups)).backward()
    if grad_clip > 0:
        clip_grad_norms(module, grad_clip)
    optimizer.step()


def critic_step(critics: BatchedCritic, optimizer: torch.optim.Optimizer, obs: torch.Tensor,
                actions: torch.Tensor, target: torch.Tensor, mask: torch.Tensor | None = None,
                grad_clip: float = 0.0) -> torch.Tensor:
    """Eq. (5) for every agent: one step on each critic's (masked) mean squared TD error.

    obs (M, N, C), actions (M, N, A) canonical, target (N, M) from
    :func:`~agents.learn.updates.td_target`, mask (M,) or ``None``; returns the (N,) losses.
    """
    losses = masked_means((critics(obs, actions) - target) ** 2, mask)
    _step(critics, optimizer, losses, grad_clip)
    return losses.detach()


def joint_actions(actions: torch.Tensor, own: torch.Tensor) -> torch.Tensor:
    """(M, N, A) batch actions and (N, M, A) actions of each agent's own -> (N, M, N, A):
    for each agent i the joint action with its entry replaced by ``own[i]``."""
    n = actions.shape[1]
    diagonal = torch.eye(n, dtype=torch.bool, device=actions.device).reshape(n, 1, n, 1)
    return torch.where(diagonal, own.unsqueeze(2), actions.unsqueeze(0))


class AgentCritic:
    """One agent's critic of a :class:`BatchedCritic`, as the per-agent rules call one."""

    def __init__(self, critics: BatchedCritic, agent: int) -> None:
        self.critics, self.agent = critics, agent

    def __call__(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """(M, N, C) observations and (M, N, A) actions -> agent's (M,) values."""
        return self.critics(obs, actions)[self.agent]


def actor_step(critics: BatchedCritic, actors: Batched, optimizer: torch.optim.Optimizer,
               obs: torch.Tensor, actions: torch.Tensor, policy_pre: torch.Tensor,
               mask: torch.Tensor | None = None, action_reg: float = 0.0,
               grad_clip: float = 0.0, cloning: CloningTerm | None = None) -> torch.Tensor:
    """Eq. (6) for every agent: one step of the actors up their critics; the (N,) losses.

    ``policy_pre`` (N, M, A) is each agent's pre-tanh actor output (with gradient); agent
    i's loss is :func:`~agents.learn.updates.actor_update`'s, ``-mean Q_i(x, a with
    mu_i(o_i)) + action_reg * mean(policy_pre_i ** 2)``, plus
    :func:`~agents.learn.updates.cloning_loss` when ``cloning`` is given (the Q term then
    over its mean ``|Q|`` when ``cloning.scale_q``); only ``optimizer``'s parameters step.
    """
    own = canonical(torch.tanh(policy_pre))
    with _frozen(critics):
        q = critics(obs, joint_actions(actions, own))                     # (N, M)
        if cloning is not None and cloning.scale_q:
            q = q / q.abs().mean(dim=-1, keepdim=True).detach().clamp_min(1e-6)
        reg = (policy_pre ** 2).mean(dim=-1)
        losses = masked_means(-q + action_reg * reg, mask)
        if cloning is not None:
            losses = losses + torch.stack([
                cloning_loss(AgentCritic(critics, i), obs, actions, i, own[i], cloning)
                for i in range(len(own))])
    _step(actors, optimizer, losses, grad_clip)
    return losses.detach()
