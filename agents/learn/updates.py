"""Update rules of the actor-critic learners as plain functions of networks and tensors.

The rules of the paper, section IV-D/E: :func:`td_target` (eq. 4), :func:`critic_update`
(eq. 5), :func:`actor_update` (eq. 6) and :func:`soft_update` (Algorithm 1, line 29); each
takes networks, an optimiser and tensors and returns the loss it minimised, so a learner
(:mod:`agents.learn.base`) only wires them together. :func:`add_noise` is the Gaussian
exploration every learner's ``act`` applies. :class:`CloningTerm` and :func:`cloning_loss`
add the optional behaviour-cloning term on demonstrations to the actor's loss (Nair et al.
2018, "Overcoming exploration in reinforcement learning with demonstrations").
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from agents.learn.action_map import canonical
from agents.learn.networks import Critic


def td_target(rewards: torch.Tensor, terminated: torch.Tensor, next_q: torch.Tensor,
              gamma: float) -> torch.Tensor:
    """Eq. (4): ``r + gamma * (1 - terminated) * Q'``; all (B,), no gradient kept."""
    return (rewards + gamma * (1.0 - terminated) * next_q).detach()


def _masked_mean(values: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    if mask is None:
        return values.mean()
    return (values * mask).sum() / mask.sum().clamp_min(1.0)


def _step(optimizer: torch.optim.Optimizer, loss: torch.Tensor, grad_clip: float) -> None:
    """Zero, backpropagate, clip the global norm (if > 0) and step."""
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    if grad_clip > 0:
        params = [p for group in optimizer.param_groups for p in group["params"]]
        nn.utils.clip_grad_norm_(params, grad_clip)
    optimizer.step()


@contextlib.contextmanager
def _frozen(module: nn.Module) -> Iterator[None]:
    """Let gradients flow through ``module`` without accumulating in its parameters."""
    flags = [p.requires_grad for p in module.parameters()]
    module.requires_grad_(False)
    try:
        yield
    finally:
        for p, flag in zip(module.parameters(), flags, strict=True):
            p.requires_grad_(flag)


def critic_update(critic: Critic, optimizer: torch.optim.Optimizer, obs: torch.Tensor,
                  actions: torch.Tensor, target: torch.Tensor, mask: torch.Tensor | None = None,
                  grad_clip: float = 0.0) -> float:
    """Eq. (5): one Adam step on the (masked) mean squared TD error; returns that loss.

    obs (B, N, D), actions (B, N, A) canonical, target (B,) from :func:`td_target`,
    mask (B,) weights (1 = counts) or ``None`` for all.
    """
    loss = _masked_mean((critic(obs, actions) - target) ** 2, mask)
    _step(optimizer, loss, grad_clip)
    return float(loss.detach())


@dataclass(frozen=True)
class CloningTerm:
    """The behaviour-cloning term of an actor's loss, on the demonstrations of a batch."""

    demo: torch.Tensor
    """(B,) 1.0 on demonstration samples (their batch action is the demonstrated one), or
    (B, N): per agent (a teacher's corrections)."""
    weight: float
    """Weight of the term (``Hyperparameters.bc_weight``, ``teacher_weight``)."""
    q_filter: bool = False
    """Only where the critic values the demonstrated action above the actor's."""
    targets: torch.Tensor | None = None
    """(B, N, A) the demonstrated actions; None: the batch's actions are."""
    scale_q: bool = False
    """Divide the actor's Q term by its batch's mean ``|Q|`` (TD3+BC, Fujimoto and Gu 2021),
    so the term's ``weight`` is relative to a Q term of size 1 whatever the reward's scale."""


def cloning_loss(critic: Critic, obs: torch.Tensor, actions: torch.Tensor, agent: int,
                 policy_action: torch.Tensor, term: CloningTerm) -> torch.Tensor:
    """``weight * sum_demo |mu_i(o_i) - a_i|^2 / #demo``: the squared distance between the
    actor's canonical action ``policy_action`` (B, A) and the demonstrated one (``term.targets``
    where given, else the batch's ``actions``) of agent ``agent``, summed over the kept
    demonstration samples (``term.demo``, per sample or per sample and agent) and divided by
    their count; with ``q_filter`` a sample is kept only where ``Q(x, a) > Q(x, a with
    mu_i(o_i))``."""
    shown = term.demo if term.demo.dim() == 1 else term.demo[:, agent]
    demonstrated = actions if term.targets is None else term.targets
    keep = shown
    if term.q_filter:
        with torch.no_grad():
            joint = actions.clone()
            joint[:, agent] = policy_action.detach()
            keep = keep * (critic(obs, demonstrated) > critic(obs, joint)).float()
    error = ((policy_action - demonstrated[:, agent]) ** 2).sum(dim=-1)
    return term.weight * (keep * error).sum() / shown.sum().clamp_min(1.0)


def actor_update(critic: Critic, optimizer: torch.optim.Optimizer, obs: torch.Tensor,
                 actions: torch.Tensor, agent: int, policy_pre: torch.Tensor,
                 mask: torch.Tensor | None = None, action_reg: float = 0.0,
                 grad_clip: float = 0.0, cloning: CloningTerm | None = None) -> float:
    """Eq. (6): one step of the actor behind ``policy_pre`` up the critic; returns its loss.

    ``policy_pre`` (B, A) is the actor's pre-tanh output for agent ``agent``, computed with
    gradient from the same observations; the joint action is ``actions`` (B, N, A) with that
    agent's entry replaced by ``canonical(tanh(policy_pre))``. The loss is
    ``-mean Q + action_reg * mean(policy_pre ** 2)``, plus :func:`cloning_loss` when
    ``cloning`` is given; only ``optimizer``'s parameters step.
    """
    joint = actions.clone()
    joint[:, agent] = canonical(torch.tanh(policy_pre))
    with _frozen(critic):
        q = critic(obs, joint)
        reg = (policy_pre ** 2).mean(dim=-1)
        loss = _masked_mean(-q + action_reg * reg, mask)
        if cloning is not None:
            loss = loss + cloning_loss(critic, obs, actions, agent, joint[:, agent], cloning)
    _step(optimizer, loss, grad_clip)
    return float(loss.detach())


@torch.no_grad()
def soft_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    """``theta' <- tau * theta + (1 - tau) * theta'`` for every parameter and float buffer."""
    for t, s in zip(target.state_dict().values(), source.state_dict().values(), strict=True):
        if t.dtype.is_floating_point:
            t.lerp_(s, tau)
        else:
            t.copy_(s)


def add_noise(actions: np.ndarray, noise_std: float,
              rng: np.random.Generator | None) -> np.ndarray:
    """``actions`` as float32, plus Gaussian noise of ``noise_std`` from ``rng`` (clipped to
    [-1, 1]) when ``noise_std`` > 0; ``ValueError`` if noise is asked for without ``rng``."""
    if noise_std > 0:
        if rng is None:
            raise ValueError("exploration noise needs an np.random.Generator (rng)")
        actions = np.clip(actions + rng.normal(0.0, noise_std, actions.shape), -1.0, 1.0)
    return actions.astype(np.float32)
