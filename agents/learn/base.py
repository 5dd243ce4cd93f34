"""What MADDPG-style learners share: centralised critics, targets, optimisers, the update loop.

:class:`ActorCriticLearner` implements the :class:`~agents.learn.learner.Learner` protocol
up to three choices a subclass makes: its actor network (``_make_actor``), its actor state
(``state_shape``, ``act``, ``observe``) and its replay and batches (``make_replay``,
``update``, ``samples_per_update``). Everything else is here once: seeded initialisation,
the per-agent update of Algorithm 1 (:meth:`ActorCriticLearner._update_agents`), checkpoint
state and the actor weights of the ``weights`` message.

One update, for every agent i in turn (Algorithm 1, lines 14-30): the critic i regresses
``Q_i(x, a_1..a_N)`` onto ``y = r_i + gamma * (1 - terminated) * Q'_i(x', a'_1..a'_N)`` with
``a'_k = mu'_k(o'_k)`` from the target actors; then actor i ascends
``Q_i(x, a_1, .., mu_i(o_i), .., a_N)`` with the other agents' actions from the batch (as in
MADDPG); after all agents, every target network is smoothed with ``tau``. One sampled batch
serves all agents of an update (Algorithm 1 samples per agent; same expectation, less
sampling). Terminated steps (goal reached) do not bootstrap; truncated ones (step limit) do,
from the final observation ``x'``: running out of time is not a state of the task.

Actions enter the critic canonical (direction scaled to unit norm, ``agents.learn.action_map``):
the actions a trainer rebuilds from applied commands are canonical, and the actor's are made
so, so the critic values the command the engine receives.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from torch import nn

from agents.learn.action_map import ACTION_SIZE, canonical
from agents.learn.hparams import Hyperparameters
from agents.learn.learner import ActorState
from agents.learn.networks import Critic
from agents.learn.updates import (
    CloningTerm,
    actor_update,
    critic_update,
    soft_update,
    td_target,
)


class ActorCriticLearner:
    """N actors and N centralised critics with target copies and Adam optimisers."""

    algo = ""
    """The ``Hyperparameters.algo`` this learner implements (its registry name)."""

    def __init__(self, n_agents: int, obs_size: int, hparams: Hyperparameters,
                 device: str | torch.device = "cpu") -> None:
        if hparams.algo != self.algo:
            raise ValueError(f"{type(self).__name__} needs algo {self.algo!r}, got "
                             f"{hparams.algo!r} (use agents.learn.registry.make_learner)")
        if n_agents < 1 or obs_size < 1:
            raise ValueError(f"need n_agents >= 1 and obs_size >= 1, got {n_agents}, {obs_size}")
        self.n_agents, self.obs_size, self.hparams = n_agents, obs_size, hparams
        self.action_size = ACTION_SIZE
        self.device = torch.device(device)
        with torch.random.fork_rng(devices=[]):   # seeded init, global torch RNG untouched
            torch.manual_seed(hparams.seed)
            self.actors = nn.ModuleList(self._make_actor() for _ in range(n_agents))
            self.critics = nn.ModuleList(
                Critic(n_agents, self.critic_obs_size, ACTION_SIZE, hparams.hidden)
                for _ in range(n_agents))
        self.actors.to(self.device)
        self.critics.to(self.device)
        self.target_actors = copy.deepcopy(self.actors).requires_grad_(False)
        self.target_critics = copy.deepcopy(self.critics).requires_grad_(False)
        self.actor_opts = [torch.optim.Adam(a.parameters(), lr=hparams.lr_actor)
                           for a in self.actors]
        self.critic_opts = [torch.optim.Adam(c.parameters(), lr=hparams.lr_critic)
                            for c in self.critics]
        self.updates = 0
        """Updates done so far (each: all critics, all actors, target smoothing)."""

    def _make_actor(self) -> nn.Module:
        raise NotImplementedError

    @property
    def critic_obs_size(self) -> int:
        """What the critics see of each agent besides its action: its observation ``D``
        (a subclass whose critics also see an actor's memory adds its size)."""
        return self.obs_size

    @property
    def state_shape(self) -> tuple[int, ...]:
        """Per-agent actor state layout; ``(0,)``: no state (feed-forward actors)."""
        return (0,)

    # ---- acting state ------------------------------------------------------------------

    def initial_state(self, n_worlds: int) -> ActorState:
        """Zero states of ``n_worlds`` worlds: (n_worlds, N, *state_shape) float32."""
        return np.zeros((n_worlds, self.n_agents, *self.state_shape), np.float32)

    @staticmethod
    def reset_state(state: ActorState, reset: np.ndarray) -> ActorState:
        """A copy of (K, N, ...) ``state`` with the worlds where ``reset`` (K,) is true zeroed.

        Call it with a frame's ``reset`` flags before acting on that frame (or with
        ``terminated | truncated`` after the step that ended an episode).
        """
        out = np.array(state, dtype=np.float32, copy=True)
        out[np.asarray(reset, bool)] = 0.0
        return out

    # ---- shared helpers ----------------------------------------------------------------

    def _tensor(self, array: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(np.asarray(array, dtype=np.float32), device=self.device)

    def _check_obs(self, obs: np.ndarray) -> None:
        if obs.shape[-2:] != (self.n_agents, self.obs_size):
            raise ValueError(f"obs must end in ({self.n_agents}, {self.obs_size}), "
                             f"got {obs.shape}")

    def _update_agents(self, obs: torch.Tensor, actions: torch.Tensor, rewards: torch.Tensor,
                       next_obs: torch.Tensor, terminated: torch.Tensor,
                       next_actions: torch.Tensor, mask: torch.Tensor | None,
                       policy_pre: Callable[[int], torch.Tensor],
                       demo: torch.Tensor | None = None,
                       teacher: tuple[torch.Tensor, torch.Tensor] | None = None
                       ) -> dict[str, float]:
        """Algorithm 1, lines 14-30, on M flattened samples; ``policy_pre(i)`` -> (M, A).

        ``obs`` and ``next_obs`` (M, N, :attr:`critic_obs_size`) are what the critics see of
        x and x' (the observations, for a recurrent learner with the actors' memory).

        ``demo`` (M,) flags demonstration samples; with ``bc_weight`` > 0 each actor's loss
        gets the behaviour-cloning term on them (:func:`~agents.learn.updates.cloning_loss`).
        ``teacher`` is (the teacher's (M, N, A) actions, their (M, N) mask); with a teacher
        (``Hyperparameters.teaches``) each actor's loss gets the same term toward them.
        Returns ``critic_loss``/``actor_loss`` (mean over agents) and per agent
        (``critic_loss_0``, ...).
        """
        hp, losses = self.hparams, {}
        actions = canonical(actions)
        cloning = (CloningTerm(demo, hp.bc_weight, hp.bc_q_filter)
                   if hp.bc_weight > 0 and demo is not None else None)
        if hp.teaches and teacher is not None:
            cloning = CloningTerm(teacher[1], hp.teacher_weight, targets=canonical(teacher[0]))
        for i in range(self.n_agents):
            with torch.no_grad():
                next_q = self.target_critics[i](next_obs, next_actions)
            target = td_target(rewards[:, i], terminated, next_q, hp.gamma)
            losses[f"critic_loss_{i}"] = critic_update(
                self.critics[i], self.critic_opts[i], obs, actions, target, mask, hp.grad_clip)
            losses[f"actor_loss_{i}"] = actor_update(
                self.critics[i], self.actor_opts[i], obs, actions, i, policy_pre(i), mask,
                hp.action_reg, hp.grad_clip, cloning)
        for nets, targets in ((self.actors, self.target_actors),
                              (self.critics, self.target_critics)):
            for net, tgt in zip(nets, targets, strict=True):
                soft_update(tgt, net, hp.tau)
        self.updates += 1
        for kind in ("critic_loss", "actor_loss"):
            losses[kind] = float(np.mean([losses[f"{kind}_{i}"] for i in range(self.n_agents)]))
        return losses

    # ---- checkpoint state and actor weights --------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """Weights, target weights, optimiser states and the update count (for resuming)."""
        return {
            "actors": [m.state_dict() for m in self.actors],
            "critics": [m.state_dict() for m in self.critics],
            "target_actors": [m.state_dict() for m in self.target_actors],
            "target_critics": [m.state_dict() for m in self.target_critics],
            "actor_opts": [o.state_dict() for o in self.actor_opts],
            "critic_opts": [o.state_dict() for o in self.critic_opts],
            "updates": self.updates,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s output; raises ``ValueError`` if it does not fit."""
        try:
            for key in ("actors", "critics", "target_actors", "target_critics"):
                modules = getattr(self, key)
                if len(state[key]) != len(modules):
                    raise ValueError(f"{key}: {len(state[key])} entries for "
                                     f"{len(modules)} agents")
                for module, sd in zip(modules, state[key], strict=True):
                    module.load_state_dict(sd)
            for key in ("actor_opts", "critic_opts"):
                for opt, sd in zip(getattr(self, key), state[key], strict=True):
                    opt.load_state_dict(sd)
            self.updates = int(state["updates"])
        except (KeyError, RuntimeError, TypeError) as e:
            raise ValueError(f"learner state does not fit this {type(self).__name__}: {e}") from e

    def actor_arrays(self) -> dict[str, np.ndarray]:
        """Every actor's parameters as float32 numpy arrays named ``<agent>.<parameter>``."""
        return {f"{i}.{name}": t.detach().cpu().numpy().astype(np.float32)
                for i, actor in enumerate(self.actors)
                for name, t in actor.state_dict().items()}

    def load_actor_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        """Copy :meth:`actor_arrays` output into the actors; ``ValueError`` if unfit."""
        expected = set(self.actor_arrays())
        if set(arrays) != expected:
            missing, extra = sorted(expected - set(arrays)), sorted(set(arrays) - expected)
            raise ValueError(f"weights do not fit the actors: missing {missing[:3]}, "
                             f"unexpected {extra[:3]}")
        for i, actor in enumerate(self.actors):
            state = {name: torch.from_numpy(np.array(arrays[f"{i}.{name}"]))
                     for name in actor.state_dict()}
            try:
                actor.load_state_dict(state)
            except RuntimeError as e:
                raise ValueError(f"weights of agent {i} do not fit: {e}") from e
