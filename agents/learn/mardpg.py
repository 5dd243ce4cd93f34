"""fast-MARDPG (paper, IV-E, Algorithm 1): LSTM actors, MADDPG's critics, online updates.

:class:`MARDPG` is the :class:`~agents.learn.base.ActorCriticLearner` with one
:class:`~agents.learn.networks.RecurrentActor` per agent (batched:
:class:`~agents.learn.batched.BatchedRecurrentActor`; one shared by all with
``share_params``, each agent still with its own LSTM state). Its actor state is the LSTM state
of every world and agent, ``(K, N, 2, H)`` (h then c): ``act`` steps it once per tick, and
it learns from windows of a :class:`~agents.learn.replay.SequenceReplay` that stores the
states around each step (see :mod:`agents.learn.replay` for how stored states and windows
are used). The critics are MADDPG's networks on Algorithm 1's ``Q(x, h, a)``: besides every
agent's observation and action they see every actor's LSTM output ``h_k`` at that step, the
actor's memory of its episode. Without it a critic cannot value what only memory tells (a cue
seen ticks ago, :mod:`agents.learn.probe`), and its gradient teaches the actor to ignore its
memory. Registered as ``mardpg`` in :mod:`agents.learn.registry`.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np
import torch

from agents.learn.action_map import ACTION_SIZE, canonical
from agents.learn.base import ActorCriticLearner
from agents.learn.batched import BatchedRecurrentActor, pack_states, unpack_states
from agents.learn.hparams import Hyperparameters
from agents.learn.learner import ActorState
from agents.learn.replay import SequenceBatch, SequenceReplay
from agents.learn.updates import add_noise

log = logging.getLogger("acs.learn")


class MARDPG(ActorCriticLearner):
    """fast-MARDPG: LSTM actors, MADDPG's critics, updates on windows with stored states."""

    algo = "mardpg"

    @property
    def state_shape(self) -> tuple[int, ...]:
        """Per agent: the LSTM's h and c, ``(2, lstm_hidden)``."""
        return (2, self.hparams.lstm_hidden)

    @property
    def critic_obs_size(self) -> int:
        """Per agent, the critics see the observation and the actor's LSTM output: D + H."""
        return self.obs_size + self.hparams.lstm_hidden

    def _make_actors(self, groups: int, shared: bool) -> BatchedRecurrentActor:
        hp = self.hparams
        return BatchedRecurrentActor(groups, self.n_agents, self.actor_input_size, ACTION_SIZE,
                                     hp.hidden, hp.lstm_hidden, shared)

    @property
    def samples_per_update(self) -> int:
        """Windows per update: ``batch_size // seq_len`` (at least 1), so that an update
        trains on about ``batch_size`` steps."""
        return max(1, self.hparams.batch_size // self.hparams.seq_len)

    @torch.no_grad()
    def act(self, obs: np.ndarray, state: ActorState, noise_std: float = 0.0,
            rng: np.random.Generator | None = None) -> tuple[np.ndarray, ActorState]:
        """One step of K worlds: (K, N, D) obs and (K, N, 2, H) states -> (K, N, 3) actions
        and the (K, N, 2, H) states after seeing ``obs``; exploration noise as in
        :func:`~agents.learn.updates.add_noise`."""
        obs = np.asarray(obs, np.float32)
        self._check_obs(obs)
        if obs.ndim != 3 or np.shape(state) != (obs.shape[0], self.n_agents, *self.state_shape):
            raise ValueError(f"need (K, N, D) obs and matching (K, N, 2, H) hidden state, "
                             f"got {obs.shape} and {np.shape(state)}")
        x = self._tensor(obs).transpose(0, 1).unsqueeze(1)     # (N, T = 1, K, D)
        features, lstm_state = self.actors.features(self._actor_in(x),
                                                    unpack_states(self._tensor(state)))
        actions = torch.tanh(self._actor_out(self.actors.head(features), x))
        new_state = pack_states(lstm_state).numpy(force=True)
        return add_noise(actions[:, 0].transpose(0, 1).numpy(force=True), noise_std,
                         rng), new_state

    def observe(self, obs: np.ndarray, state: ActorState) -> ActorState:
        """The LSTM states after the actors see ``obs`` (:meth:`act` without noise)."""
        return self.act(obs, state)[1]

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s output (``ValueError`` if it does not fit).

        A state saved before the critics saw the actors' memory (their first layer sized
        for observations and actions alone) still gives its actors, target actors, actor
        optimisers and update count; its critics cannot take the memory, so the critics,
        target critics and their optimisers stay as initialised, with a warning (acting and
        evaluation are unchanged; training resumed from it relearns the critics).
        """
        if _critics_without_memory(state, self.n_agents, self.obs_size):
            log.warning("fast-MARDPG state from before the critics saw the actors' memory: "
                        "actors restored, critics start afresh")
            fresh = self.state_dict()
            state = {**state, **{key: fresh[key]
                                 for key in ("critics", "target_critics", "critic_opts")}}
        super().load_state_dict(state)

    def make_replay(self, n_worlds: int) -> SequenceReplay:
        """Sequence rings of ``n_worlds`` worlds, ``buffer_size`` steps in all."""
        hp = self.hparams
        return SequenceReplay(hp.buffer_size, n_worlds, self.n_agents, self.obs_size,
                              hp.lstm_hidden, hp.seq_len, hp.burn_in)

    def update(self, batch: SequenceBatch) -> dict[str, float]:
        """One update on B windows of W steps (losses only on ``batch.loss_mask``); returns
        ``critic_loss``/``actor_loss``, mean and per agent.

        The LSTMs unroll over whole windows (burn-in included, with gradient), but the
        actors' heads and every critic only see the steps that carry a loss (about
        ``batch_size`` of the B * W; see :func:`loss_steps`): the burn-in and padding steps
        a masked mean over all B * W would weigh by zero are left out rather than computed.
        The critics see every agent's observation and LSTM output there (:meth:`_with_memory`);
        the target critics the target actors' outputs over the next observations.
        """
        window, step, weights = loss_steps(batch.loss_mask)
        window, step = window.to(self.device), step.to(self.device)
        mask = None if weights is None else self._tensor(weights)
        memory, next_memory = self.memories(batch, window, step)

        def rows(array: np.ndarray) -> torch.Tensor:
            return self._tensor(array)[window, step]

        obs, next_obs = rows(batch.obs), rows(batch.next_obs)                # (M, N, D)
        with torch.no_grad():
            next_actions = canonical(torch.tanh(self._actor_out(
                self.target_actors.head(next_memory), next_obs.transpose(0, 1))))

        return self._update_agents(
            self._with_memory(obs, memory), rows(batch.actions),
            rows(batch.rewards), self._with_memory(next_obs, next_memory),
            rows(batch.terminated), next_actions.transpose(0, 1), mask,
            self._actor_out(self.actors.head(memory), obs.transpose(0, 1)),
            teacher=None if batch.teacher is None else (rows(batch.teacher),
                                                        rows(batch.teacher_mask)))

    def memories(self, batch: SequenceBatch, window: torch.Tensor,
                 step: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Every agent's (N, M, H) LSTM outputs at the M (``window``, ``step``) positions:
        the actors' over the windows' observations x from the stored states h (with
        gradient), and the target actors' over the next observations x' from the stored h'
        (without)."""
        def unrolled(actors: BatchedRecurrentActor, obs: np.ndarray,
                     state: np.ndarray) -> torch.Tensor:
            x = self._tensor(obs).permute(2, 1, 0, 3)                 # (N, W, B, D)
            features, _ = actors.features(self._actor_in(x), unpack_states(self._tensor(state)))
            return features[:, step, window]

        with torch.no_grad():
            targets = unrolled(self.target_actors, batch.next_obs, batch.next_hidden)
        return unrolled(self.actors, batch.obs, batch.hidden), targets

    @staticmethod
    def _with_memory(obs: torch.Tensor, memory: torch.Tensor) -> torch.Tensor:
        """(M, N, D) observations and the (N, M, H) LSTM outputs -> the critics' (M, N, D + H)
        view of them; the outputs enter without gradient (the actor learns through its
        action, Algorithm 1 line 24)."""
        return torch.cat([obs, memory.transpose(0, 1).detach()], dim=-1)


def _critics_without_memory(state: dict[str, Any], n_agents: int, obs_size: int) -> bool:
    """Whether ``state``'s critics take observations and actions only (no memory input)."""
    try:
        first = state["critics"][0]["net.0.weight"]
    except (KeyError, IndexError, TypeError):
        return False
    return tuple(first.shape[1:]) == (n_agents * (obs_size + ACTION_SIZE),)


def loss_steps(loss_mask: np.ndarray) -> tuple[torch.Tensor, torch.Tensor, np.ndarray | None]:
    """The (window, step) indices of the M positions of a (B, W) ``loss_mask`` that carry a
    loss, and their weights (``None`` when all are 1, the mask of a
    :class:`~agents.learn.replay.SequenceBatch`).

    A mean over these M steps (weighted, if weights are given) is the masked mean over all
    B * W, the left-out steps having weight 0. A mask without any loss keeps every step,
    with its zero weights, so such an update is what the masked mean over all B * W gives.
    """
    flat = np.asarray(loss_mask, np.float32).reshape(-1)
    kept = np.flatnonzero(flat)
    if kept.size == 0:
        kept = np.arange(flat.size)
    weights = None if bool(np.all(flat[kept] == 1.0)) else flat[kept]
    window, step = np.divmod(kept, np.shape(loss_mask)[1])
    return torch.from_numpy(window), torch.from_numpy(step), weights


UNSUPPORTED = {"bc_weight": 0.0, "bc_q_filter": False}
"""Options fast-MARDPG does not implement yet, with the only value it accepts: its windows
carry no demonstration flags. (Nor does it fly with ``FlightOptions.action_repeat`` > 1: a
held action would need the LSTM to skip ticks; :func:`agents.learn.overrides.resolve`
refuses that pairing.)"""


def make_learner(hparams: Hyperparameters, n_agents: int, obs_size: int,
                 device: str | torch.device = "cpu", observation: Any = None) -> MARDPG:
    """A fast-MARDPG learner freshly initialised from ``hparams.seed`` (registry entry point);
    ``observation`` is the layout the ``ego`` view needs; ``ValueError`` for an option of
    :data:`UNSUPPORTED` it cannot honour."""
    for name, value in UNSUPPORTED.items():
        if getattr(hparams, name) != value:
            raise ValueError(f"mardpg does not support {name}={getattr(hparams, name)!r} "
                             f"(only {value!r}); use maddpg")
    return MARDPG(n_agents, obs_size, hparams, device, observation)
