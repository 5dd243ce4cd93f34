"""What MADDPG-style learners share: centralised critics, targets, optimisers, the update.

:class:`ActorCriticLearner` implements the :class:`~agents.learn.learner.Learner` protocol
up to three choices a subclass makes: its actor networks (``_make_actors``), its actor state
(``state_shape``, ``act``, ``observe``) and its replay and batches (``make_replay``,
``update``, ``samples_per_update``). Everything else is here once: seeded initialisation,
the update of Algorithm 1 for all agents (:meth:`ActorCriticLearner._update_agents`),
checkpoint state and the actor weights of the ``weights`` message.

One update (Algorithm 1, lines 14-30), for every agent i: the critic i regresses
``Q_i(x, a_1..a_N)`` onto ``y = r_i + gamma * (1 - terminated) * Q'_i(x', a'_1..a'_N)`` with
``a'_k = mu'_k(o'_k)`` from the target actors; then actor i ascends
``Q_i(x, a_1, .., mu_i(o_i), .., a_N)`` with the other agents' actions from the batch (as in
MADDPG); then every target network is smoothed with ``tau``. One sampled batch serves all
agents of an update (Algorithm 1 samples per agent; same expectation, less sampling).
Terminated steps (goal reached) do not bootstrap; truncated ones (step limit) do, from the
final observation ``x'``: running out of time is not a state of the task.

The N actors and the N critics are each one batched module (:mod:`agents.learn.batched`)
with one optimiser, so all agents' critics step at once, then all actors
(:mod:`agents.learn.batched_updates`). That is the agent-after-agent loop's arithmetic: critic
i's step depends on nothing of another agent's networks, actor i's on its own critic after
its step and on the batch's actions of the others. With ``Hyperparameters.share_params`` the
N agents share one actor and one critic (inputs ending in the agent's one-hot id), which then
learn from every agent's samples. Everything outside (checkpoints, weights messages) keeps
the per-agent layout: one state dict per agent's network (one in all when shared).

Every tensor lives on :attr:`ActorCriticLearner.device`, the networks' device: batches are
moved there when an update starts (:meth:`ActorCriticLearner._tensor`) and the losses come
back in one transfer at its end.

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
from agents.learn.batched import Batched, BatchedCritic
from agents.learn.batched_updates import actor_step, critic_step
from agents.learn.features import EgoView, layout_of
from agents.learn.hparams import Hyperparameters
from agents.learn.learner import ActorState
from agents.learn.optim_state import join_state, split_state
from agents.learn.updates import CloningTerm, soft_update, td_target

NETWORKS = ("actors", "critics", "target_actors", "target_critics")
"""The batched networks of a learner, as its state dict names them."""
OPTIMISERS = ("actor_opts", "critic_opts")
"""Its optimisers, as its state dict names them (one state per agent's network)."""


class ActorCriticLearner:
    """N actors and N centralised critics (or one of each, shared) with target copies and
    Adam optimisers, each set batched into one module."""

    algo = ""
    """The ``Hyperparameters.algo`` this learner implements (its registry name)."""

    def __init__(self, n_agents: int, obs_size: int, hparams: Hyperparameters,
                 device: str | torch.device = "cpu", observation: Any = None) -> None:
        if hparams.algo != self.algo:
            raise ValueError(f"{type(self).__name__} needs algo {self.algo!r}, got "
                             f"{hparams.algo!r} (use agents.learn.registry.make_learner)")
        if n_agents < 1 or obs_size < 1:
            raise ValueError(f"need n_agents >= 1 and obs_size >= 1, got {n_agents}, {obs_size}")
        self.n_agents, self.obs_size, self.hparams = n_agents, obs_size, hparams
        self.action_size = ACTION_SIZE
        self.observation = None if observation is None else layout_of(observation)
        """The observation layout (name, size, unit per field), when the learner was given
        one; the ``ego`` view needs it."""
        self.view = None
        """The actors' :class:`~agents.learn.features.EgoView` (None: they see ``raw``)."""
        if hparams.actor_features == "ego":
            if self.observation is None:
                raise ValueError("actor_features 'ego' needs the observation layout "
                                 "(make_learner(..., observation=info.observation))")
            self.view = EgoView(self.observation)
            if self.view.obs_size != obs_size:
                raise ValueError(f"the observation layout has {self.view.obs_size} values, "
                                 f"obs_size is {obs_size}")
        self.device = torch.device(device)
        """Where every network, optimiser state and update tensor lives."""
        self.groups = 1 if hparams.share_params else n_agents
        """Networks per role: N, or 1 shared by all agents (``share_params``)."""
        shared = hparams.share_params
        self.actors: Batched = self._make_actors(self.groups, shared)
        self.critics = BatchedCritic(self.groups, n_agents, self.critic_obs_size, ACTION_SIZE,
                                     hparams.hidden, shared)
        with torch.random.fork_rng(devices=[]):   # seeded init, global torch RNG untouched
            torch.manual_seed(hparams.seed)      # the per-agent networks' init, in order
            fresh = {key: [getattr(self, key).fresh().state_dict() for _ in range(self.groups)]
                     for key in ("actors", "critics")}
        for key, states in fresh.items():
            getattr(self, key).load_agents(states)
        self.actors.to(self.device)
        self.critics.to(self.device)
        self.target_actors = copy.deepcopy(self.actors).requires_grad_(False)
        self.target_critics = copy.deepcopy(self.critics).requires_grad_(False)
        self.actor_opt = _adam(hparams.lr_actor)(list(self.actors.parameters()))
        self.critic_opt = _adam(hparams.lr_critic)(list(self.critics.parameters()))
        self.updates = 0
        """Updates done so far (each: all critics, all actors, target smoothing)."""

    @property
    def actor_input_size(self) -> int:
        """What each actor sees per step: the observation, or its ``ego`` features."""
        return self.obs_size if self.view is None else self.view.size

    def _actor_in(self, obs: torch.Tensor) -> torch.Tensor:
        """What the actors see of (..., D) observations (their view)."""
        return obs if self.view is None else self.view.features(obs)

    def _actor_out(self, pre: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
        """(..., A) actor pre-activations at ``obs`` with the direction in east/north."""
        return pre if self.view is None else self.view.to_world(pre, obs)

    def _make_actors(self, groups: int, shared: bool) -> Batched:
        """The batched actors: ``groups`` networks, inputs ending in the agent id if
        ``shared``; parameters are filled in afterwards."""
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
                       policy_pre: torch.Tensor,
                       demo: torch.Tensor | None = None,
                       teacher: tuple[torch.Tensor, torch.Tensor] | None = None
                       ) -> dict[str, float]:
        """Algorithm 1, lines 14-30, for all agents on M flattened samples.

        ``obs`` and ``next_obs`` (M, N, :attr:`critic_obs_size`) are what the critics see of
        x and x' (the observations, for a recurrent learner with the actors' memory);
        ``next_actions`` (M, N, A) the target actors' canonical actions at x';
        ``policy_pre`` (N, M, A) each actor's pre-tanh output at x, with gradient.

        ``demo`` (M,) flags demonstration samples; with ``bc_weight`` > 0 each actor's loss
        gets the behaviour-cloning term on them (:func:`~agents.learn.updates.cloning_loss`).
        ``teacher`` is (the teacher's (M, N, A) actions, their (M, N) mask); with a teacher
        (``Hyperparameters.teaches``) each actor's loss gets the same term toward them.
        Returns ``critic_loss``/``actor_loss`` (mean over agents) and per agent
        (``critic_loss_0``, ...).
        """
        hp = self.hparams
        actions = canonical(actions)
        cloning = (CloningTerm(demo, hp.bc_weight, hp.bc_q_filter)
                   if hp.bc_weight > 0 and demo is not None else None)
        if hp.teaches and teacher is not None:
            cloning = CloningTerm(teacher[1], hp.teacher_weight, targets=canonical(teacher[0]),
                                  scale_q=True)
        with torch.no_grad():
            next_q = self.target_critics(next_obs, next_actions)          # (N, M)
        target = td_target(rewards.T, terminated, next_q, hp.gamma)
        critic_losses = critic_step(self.critics, self.critic_opt, obs, actions, target, mask,
                                    hp.grad_clip)
        actor_losses = actor_step(self.critics, self.actors, self.actor_opt, obs, actions,
                                  policy_pre, mask, hp.action_reg, hp.grad_clip, cloning)
        soft_update(self.target_actors, self.actors, hp.tau)
        soft_update(self.target_critics, self.critics, hp.tau)
        self.updates += 1
        critic, actor = torch.stack([critic_losses, actor_losses]).tolist()   # one transfer
        losses = {}
        for i in range(self.n_agents):
            losses[f"critic_loss_{i}"], losses[f"actor_loss_{i}"] = critic[i], actor[i]
        losses["critic_loss"], losses["actor_loss"] = float(np.mean(critic)), float(np.mean(actor))
        return losses

    # ---- checkpoint state and actor weights --------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """Weights, target weights, optimiser states and the update count (for resuming),
        one entry per agent's network (one in all when shared), as each agent's own modules
        and optimisers would hold them."""
        modules = {key: [getattr(self, key).agent(g) for g in range(self.groups)]
                   for key in NETWORKS}
        state: dict[str, Any] = {key: [m.state_dict() for m in modules[key]]
                                 for key in NETWORKS}
        for key, opt, net, lr in (("actor_opts", self.actor_opt, "actors", self.hparams.lr_actor),
                                  ("critic_opts", self.critic_opt, "critics",
                                   self.hparams.lr_critic)):
            state[key] = split_state(opt.state_dict(), modules[net], _adam(lr))
        state["updates"] = self.updates
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s output (per-agent entries, stacked into the batched
        networks); raises ``ValueError`` if it does not fit."""
        try:
            for key in (*NETWORKS, *OPTIMISERS):
                if len(state[key]) != self.groups:
                    raise ValueError(f"{key}: {len(state[key])} entries for {self.groups} "
                                     f"network(s)")
            for key in NETWORKS:
                getattr(self, key).load_agents(state[key])
            self.actor_opt.load_state_dict(join_state(state["actor_opts"]))
            self.critic_opt.load_state_dict(join_state(state["critic_opts"]))
            self.updates = int(state["updates"])
        except (KeyError, RuntimeError, TypeError) as e:
            raise ValueError(f"learner state does not fit this {type(self).__name__}: {e}") from e

    def actor_arrays(self) -> dict[str, np.ndarray]:
        """Every actor's parameters as float32 numpy arrays named ``<agent>.<parameter>``
        (``0.<parameter>`` alone when the agents share one actor)."""
        weights = self.actors.state_dict()
        return {f"{g}.{name}": t[g].numpy(force=True).astype(np.float32)
                for g in range(self.groups) for name, t in weights.items()}

    def load_actor_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        """Copy :meth:`actor_arrays` output into the actors; ``ValueError`` if unfit."""
        expected = set(self.actor_arrays())
        if set(arrays) != expected:
            missing, extra = sorted(expected - set(arrays)), sorted(set(arrays) - expected)
            raise ValueError(f"weights do not fit the actors: missing {missing[:3]}, "
                             f"unexpected {extra[:3]}")
        names = list(self.actors.state_dict())
        try:
            self.actors.load_agents([
                {name: torch.from_numpy(np.array(arrays[f"{g}.{name}"])) for name in names}
                for g in range(self.groups)])
        except ValueError as e:
            raise ValueError(f"weights do not fit the actors: {e}") from e


def _adam(lr: float) -> Callable[[list[nn.Parameter]], torch.optim.Optimizer]:
    """The optimiser of every network: Adam with learning rate ``lr``."""
    return lambda params: torch.optim.Adam(params, lr=lr)
