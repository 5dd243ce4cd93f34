"""Replay buffers: single transitions for MADDPG, LSTM-state windows for fast-MARDPG.

Both are preallocated numpy rings that overwrite their oldest entries when full, and sample
with a ``np.random.Generator`` the caller passes (uniformly, with replacement), so the same
seed and the same additions give the same batches. Neither knows about Zenoh or frames: the
caller turns a frame (and the command applied to reach it) into a transition
``(x, a, r, x', terminated, truncated)``, with ``a`` the canonical action of
``agents.learn.action_map.from_command``. Both take such steps as :class:`Steps`
(``add_steps``, what :class:`~agents.learn.experience.ExperienceBuilder` calls, each buffer
keeping the columns it needs) and have ``break_episode``, so they fit the
:class:`~agents.learn.learner.Replay` protocol a learner's ``make_replay`` returns.

:class:`ReplayBuffer` (MADDPG) keeps transitions of all N agents together, since the
centralised critic needs every agent's observation and action at once.

:class:`SequenceReplay` (fast-MARDPG, Algorithm 1) keeps ``(x, h, a, r, x', h')`` per world
and step: ``h`` is each actor's LSTM state *before* it saw ``x`` (the state ``a`` was computed
from) and ``h'`` the state after (the one the next step starts from). The acting side resets
``h`` to zero when an episode starts (``Learner.reset_state``) and carries it from step to step
within one; the buffer stores what it is given and marks episode boundaries itself: a step
flagged terminated or truncated ends its world's episode, and :meth:`SequenceReplay.break_episode`
ends one early (a trainer that missed frames of a world must call it, since its next step does
not follow the last one).

How windows and stored states are used, and why:

- A sample is a window of one world's consecutive steps that never crosses an episode boundary.
  Its ``seq_len`` training steps start at a step drawn uniformly from all stored steps; the
  window ends early (right-padded, ``valid`` False) at the episode's end or at the newest
  stored step of an episode still running.
- The LSTM is unrolled over the window from the *stored* state at the window's first step:
  ``hidden`` (h) for the actor, ``next_hidden`` (h') for the target actor, whose inputs are
  the window's next observations ``x'``. With ``seq_len`` 1 and no burn-in this is Algorithm 1
  as written: the update uses the stored ``h`` and ``h'`` of single transitions, no history.
  Storing the states is what makes the recurrent update online ("fast", as in Fast-RDPG): it
  needs neither a whole episode in the buffer nor a replay of it from its first step, so
  updates run at any tick, on windows of the episodes still being played, instead of once per
  finished episode as RDPG does.
- Stored states are stale: they were computed by the actor as it was when the step was
  played, not by the one being trained (R2D2's "representational drift"). ``burn_in`` steps
  before the training steps, in the same episode, are unrolled first, without a loss, so the
  state is refreshed by the current weights before it is used (R2D2-style). A window that
  starts within ``burn_in`` steps of its episode's first stored step gets a shorter burn-in
  (``burn_in`` per sample); at a true episode start the stored state is the exact zero state.
  Gradients flow through the burn-in steps too (one LSTM call per window); only the loss is
  masked (``loss_mask``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agents.learn.action_map import ACTION_SIZE


@dataclass
class Steps:
    """One step of M worlds rebuilt from frames, with the actors' states around it."""

    worlds: np.ndarray
    """(M,) int64 ids of the worlds (sequence rings) the rows belong to."""
    obs: np.ndarray
    """(M, N, D) observations x."""
    state: np.ndarray
    """(M, N, ...) actor state before seeing x (:meth:`Learner.initial_state`'s layout)."""
    actions: np.ndarray
    """(M, N, A) canonical actions applied from x."""
    rewards: np.ndarray
    """(M, N) rewards r of the step."""
    next_obs: np.ndarray
    """(M, N, D) observations x' after the step."""
    next_state: np.ndarray
    """(M, N, ...) actor state after seeing x (the one x' is acted on from)."""
    terminated: np.ndarray
    """(M,) float32 1.0 where the episode reached its goal at x'."""
    truncated: np.ndarray
    """(M,) float32 1.0 where the episode hit its step limit at x'."""
    demo: np.ndarray | None = None
    """(M,) float32 1.0 where the step was flown by a demonstrator (``demo_worlds``);
    None: no demonstrations."""
    teacher: np.ndarray | None = None
    """(M, N, A) canonical actions a teacher would have flown instead (``teacher_*``
    hyperparameters); None: no teacher."""
    teacher_mask: np.ndarray | None = None
    """(M, N) float32 1.0 where the teacher would have flown something else than was flown."""


@dataclass
class TransitionBatch:
    """B transitions of all N agents (float32 unless noted)."""

    obs: np.ndarray
    """(B, N, D) observations x."""
    actions: np.ndarray
    """(B, N, A) actions a applied from x."""
    rewards: np.ndarray
    """(B, N) rewards r of the step."""
    next_obs: np.ndarray
    """(B, N, D) observations x' after the step (the final ones when the episode ended)."""
    terminated: np.ndarray
    """(B,) float32 1.0 where the episode reached its goal at x' (no bootstrap from x')."""
    truncated: np.ndarray
    """(B,) float32 1.0 where the episode hit its step limit at x' (bootstrap still)."""
    demo: np.ndarray | None = None
    """(B,) float32 1.0 where the transition is a demonstration (``demo_worlds``)."""
    teacher: np.ndarray | None = None
    """(B, N, A) the teacher's actions (zeros where it had none)."""
    teacher_mask: np.ndarray | None = None
    """(B, N) float32 1.0 where the teacher would have flown something else."""


@dataclass
class SequenceBatch:
    """B windows of W = burn_in + seq_len steps of one world each, right-padded with zeros."""

    obs: np.ndarray
    """(B, W, N, D) observations x."""
    actions: np.ndarray
    """(B, W, N, A) actions a."""
    rewards: np.ndarray
    """(B, W, N) rewards r."""
    next_obs: np.ndarray
    """(B, W, N, D) observations x'."""
    terminated: np.ndarray
    """(B, W) float32 1.0 where the step ended the episode by reaching its goal."""
    truncated: np.ndarray
    """(B, W) float32 1.0 where the step ended the episode at its step limit."""
    hidden: np.ndarray
    """(B, N, 2, H) stored actor state h (h then c) before the window's first step."""
    next_hidden: np.ndarray
    """(B, N, 2, H) stored state h' after the window's first step (target actor's start)."""
    valid: np.ndarray
    """(B, W) bool: the position holds a stored step (False: padding)."""
    loss_mask: np.ndarray
    """(B, W) float32 1.0 on valid positions past the burn-in: the ones that carry a loss."""
    burn_in: np.ndarray
    """(B,) int64 burn-in steps at the front of each window."""
    episode: np.ndarray
    """(B, W) int64 buffer-wide episode id of each position, -1 on padding."""
    teacher: np.ndarray | None = None
    """(B, W, N, A) the teacher's actions (zeros where it had none)."""
    teacher_mask: np.ndarray | None = None
    """(B, W, N) float32 1.0 where the teacher would have flown something else."""


def _check(name: str, array: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    if array.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {array.shape}")
    return array


class ReplayBuffer:
    """Ring buffer of MADDPG transitions (x, a, r, x', terminated, truncated) and a
    demonstration flag per transition (0 unless ``Steps.demo`` says otherwise)."""

    def __init__(self, capacity: int, n_agents: int, obs_size: int,
                 action_size: int = ACTION_SIZE) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self.capacity, self.n_agents, self.obs_size = capacity, n_agents, obs_size
        self.action_size = action_size
        self.obs = np.zeros((capacity, n_agents, obs_size), np.float32)
        self.next_obs = np.zeros_like(self.obs)
        self.actions = np.zeros((capacity, n_agents, action_size), np.float32)
        self.rewards = np.zeros((capacity, n_agents), np.float32)
        self.terminated = np.zeros(capacity, np.float32)
        self.truncated = np.zeros(capacity, np.float32)
        self.demo = np.zeros(capacity, np.float32)
        self.teacher = np.zeros_like(self.actions)
        self.teacher_mask = np.zeros_like(self.rewards)
        self._pos = 0
        self._size = 0

    def __len__(self) -> int:
        """Transitions stored."""
        return self._size

    def add(self, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray,
            next_obs: np.ndarray, terminated: np.ndarray, truncated: np.ndarray,
            demo: np.ndarray | None = None, teacher: np.ndarray | None = None,
            teacher_mask: np.ndarray | None = None) -> None:
        """Store M transitions: (M, N, D), (M, N, A), (M, N), (M, N, D), (M,), (M,), ``demo``
        (M,) flags (None: not demonstrations), and the teacher's (M, N, A) actions and (M, N)
        mask (None: no teacher)."""
        obs = np.asarray(obs, np.float32)
        m, n, d = obs.shape[0], self.n_agents, self.obs_size
        demo = np.zeros(m, np.float32) if demo is None else np.asarray(demo, np.float32)
        if teacher is None:
            teacher, teacher_mask = np.zeros((m, n, self.action_size)), np.zeros((m, n))
        columns = {
            "obs": _check("obs", obs, (m, n, d)),
            "actions": _check("actions", np.asarray(actions, np.float32),
                              (m, n, self.action_size)),
            "rewards": _check("rewards", np.asarray(rewards, np.float32), (m, n)),
            "next_obs": _check("next_obs", np.asarray(next_obs, np.float32), (m, n, d)),
            "terminated": _check("terminated", np.asarray(terminated, np.float32), (m,)),
            "truncated": _check("truncated", np.asarray(truncated, np.float32), (m,)),
            "demo": _check("demo", demo, (m,)),
            "teacher": _check("teacher", np.asarray(teacher, np.float32),
                              (m, n, self.action_size)),
            "teacher_mask": _check("teacher_mask", np.asarray(teacher_mask, np.float32),
                                   (m, n)),
        }
        if m > self.capacity:  # only the newest `capacity` survive anyway
            columns = {k: v[-self.capacity:] for k, v in columns.items()}
            m = self.capacity
        slots = (self._pos + np.arange(m)) % self.capacity
        for name, values in columns.items():
            getattr(self, name)[slots] = values
        self._pos = int((self._pos + m) % self.capacity)
        self._size = min(self._size + m, self.capacity)

    def add_steps(self, steps: Steps) -> None:
        """Store :class:`Steps` as transitions (worlds and actor states are not kept)."""
        self.add(steps.obs, steps.actions, steps.rewards, steps.next_obs, steps.terminated,
                 steps.truncated, steps.demo, steps.teacher, steps.teacher_mask)

    def break_episode(self, world: int) -> None:
        """Nothing to do: transitions stand alone, whatever world they came from."""

    def sample(self, batch_size: int, rng: np.random.Generator) -> TransitionBatch:
        """``batch_size`` transitions drawn uniformly with replacement (copies)."""
        if self._size == 0:
            raise ValueError("cannot sample from an empty ReplayBuffer")
        idx = rng.integers(0, self._size, size=batch_size)
        return TransitionBatch(obs=self.obs[idx], actions=self.actions[idx],
                               rewards=self.rewards[idx], next_obs=self.next_obs[idx],
                               terminated=self.terminated[idx], truncated=self.truncated[idx],
                               demo=self.demo[idx], teacher=self.teacher[idx],
                               teacher_mask=self.teacher_mask[idx])


class SequenceReplay:
    """Per-world rings of (x, h, a, r, x', h') steps, sampled as windows within episodes.

    ``capacity`` counts steps over all worlds; each of the ``n_worlds`` rings holds
    ``capacity // n_worlds`` of them, at least one window (``burn_in + seq_len``).
    """

    def __init__(self, capacity: int, n_worlds: int, n_agents: int, obs_size: int,
                 hidden_size: int, seq_len: int, burn_in: int = 0,
                 action_size: int = ACTION_SIZE) -> None:
        if seq_len < 1 or burn_in < 0 or n_worlds < 1:
            raise ValueError("need seq_len >= 1, burn_in >= 0 and n_worlds >= 1")
        per_world = capacity // n_worlds
        if per_world < seq_len + burn_in:
            raise ValueError(f"capacity {capacity} over {n_worlds} worlds leaves {per_world} "
                             f"steps per world, less than one window of {seq_len + burn_in}")
        self.n_worlds, self.per_world = n_worlds, per_world
        self.n_agents, self.obs_size, self.action_size = n_agents, obs_size, action_size
        self.hidden_size, self.seq_len, self.burn_in = hidden_size, seq_len, burn_in
        k, c, n = n_worlds, per_world, n_agents
        self.obs = np.zeros((k, c, n, obs_size), np.float32)
        self.next_obs = np.zeros_like(self.obs)
        self.hidden = np.zeros((k, c, n, 2, hidden_size), np.float32)
        self.next_hidden = np.zeros_like(self.hidden)
        self.actions = np.zeros((k, c, n, action_size), np.float32)
        self.rewards = np.zeros((k, c, n), np.float32)
        self.terminated = np.zeros((k, c), np.float32)
        self.truncated = np.zeros((k, c), np.float32)
        self.episode = np.full((k, c), -1, np.int64)
        self.teacher = np.zeros_like(self.actions)
        self.teacher_mask = np.zeros_like(self.rewards)
        self._pos = np.zeros(k, np.int64)
        self._count = np.zeros(k, np.int64)
        self._current = np.arange(k, dtype=np.int64)   # episode id each world writes to
        self._next_id = k

    @property
    def window(self) -> int:
        """W, the steps per sampled window: ``burn_in + seq_len``."""
        return self.burn_in + self.seq_len

    def __len__(self) -> int:
        """Steps stored over all worlds."""
        return int(self._count.sum())

    def break_episode(self, world: int) -> None:
        """End ``world``'s current episode here: its next step starts a new one."""
        self._current[world] = self._next_id
        self._next_id += 1

    def add(self, obs: np.ndarray, hidden: np.ndarray, actions: np.ndarray,
            rewards: np.ndarray, next_obs: np.ndarray, next_hidden: np.ndarray,
            terminated: np.ndarray, truncated: np.ndarray,
            worlds: np.ndarray | None = None, teacher: np.ndarray | None = None,
            teacher_mask: np.ndarray | None = None) -> None:
        """Store one step of M worlds (default all K, in order; else ``worlds`` (M,) ids).

        Shapes: obs/next_obs (M, N, D), hidden/next_hidden (M, N, 2, H), actions (M, N, A),
        rewards (M, N), terminated/truncated (M,), and a teacher's actions (M, N, A) and
        mask (M, N) (None: no teacher). A world may appear once per call.
        """
        ids = np.arange(self.n_worlds) if worlds is None else np.asarray(worlds, np.int64)
        m, n, h = len(ids), self.n_agents, self.hidden_size
        if len(np.unique(ids)) != m or (m and (ids.min() < 0 or ids.max() >= self.n_worlds)):
            raise ValueError(f"worlds must be distinct ids in [0, {self.n_worlds}), got {ids}")
        term = _check("terminated", np.asarray(terminated, np.float32), (m,))
        trunc = _check("truncated", np.asarray(truncated, np.float32), (m,))
        columns = {
            "obs": _check("obs", np.asarray(obs, np.float32), (m, n, self.obs_size)),
            "hidden": _check("hidden", np.asarray(hidden, np.float32), (m, n, 2, h)),
            "actions": _check("actions", np.asarray(actions, np.float32),
                              (m, n, self.action_size)),
            "rewards": _check("rewards", np.asarray(rewards, np.float32), (m, n)),
            "next_obs": _check("next_obs", np.asarray(next_obs, np.float32),
                               (m, n, self.obs_size)),
            "next_hidden": _check("next_hidden", np.asarray(next_hidden, np.float32),
                                  (m, n, 2, h)),
            "terminated": term, "truncated": trunc, "episode": self._current[ids],
        }
        if teacher is not None:
            columns["teacher"] = _check("teacher", np.asarray(teacher, np.float32),
                                        (m, n, self.action_size))
            columns["teacher_mask"] = _check("teacher_mask",
                                             np.asarray(teacher_mask, np.float32), (m, n))
        else:   # a slot reused by a step without a label must not keep an old one
            columns["teacher_mask"] = np.zeros((m, n), np.float32)
        slots = self._pos[ids]
        for name, values in columns.items():
            getattr(self, name)[ids, slots] = values
        self._pos[ids] = (slots + 1) % self.per_world
        self._count[ids] = np.minimum(self._count[ids] + 1, self.per_world)
        for world in ids[(term > 0) | (trunc > 0)]:
            self.break_episode(int(world))

    def add_steps(self, steps: Steps) -> None:
        """Store :class:`Steps` (``state``/``next_state``: the LSTM states h and h')."""
        self.add(steps.obs, steps.state, steps.actions, steps.rewards, steps.next_obs,
                 steps.next_state, steps.terminated, steps.truncated, worlds=steps.worlds,
                 teacher=steps.teacher, teacher_mask=steps.teacher_mask)

    def _starts(self, batch_size: int,
                rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Draw training starts; return (world, age of window start, burn-in) per sample.

        Ages count stored steps of a world from its oldest (0) to its newest (count - 1).
        """
        cum = np.cumsum(self._count)
        flat = rng.integers(0, cum[-1], size=batch_size)
        world = np.searchsorted(cum, flat, side="right")
        age = flat - (cum[world] - self._count[world])
        oldest = (self._pos[world] - self._count[world]) % self.per_world
        own = self.episode[world, (oldest + age) % self.per_world]
        burn = np.zeros(batch_size, np.int64)
        for back in range(1, self.burn_in + 1):   # same id back there => same episode between
            earlier = age - back
            same = self.episode[world, (oldest + earlier) % self.per_world] == own
            burn += (earlier >= 0) & same
        return world, age - burn, burn

    def sample(self, batch_size: int, rng: np.random.Generator) -> SequenceBatch:
        """``batch_size`` windows (uniform training starts, with replacement); see module doc."""
        if len(self) == 0:
            raise ValueError("cannot sample from an empty SequenceReplay")
        world, start, burn = self._starts(batch_size, rng)
        ages = start[:, None] + np.arange(self.window)[None, :]              # (B, W)
        oldest = (self._pos[world] - self._count[world]) % self.per_world
        slots = (oldest[:, None] + ages) % self.per_world
        w = world[:, None]
        episode = self.episode[w, slots]
        valid = (ages < self._count[w]) & (episode == episode[:, :1])
        valid &= np.cumprod(valid, axis=1).astype(bool)   # nothing after the first gap
        loss_mask = valid & (np.arange(self.window)[None, :] >= burn[:, None])

        def take(store: np.ndarray) -> np.ndarray:
            values = store[w, slots]
            keep = valid.reshape(valid.shape + (1,) * (values.ndim - 2))
            return np.where(keep, values, 0).astype(store.dtype)

        return SequenceBatch(
            obs=take(self.obs), actions=take(self.actions), rewards=take(self.rewards),
            next_obs=take(self.next_obs), terminated=take(self.terminated),
            truncated=take(self.truncated),
            hidden=self.hidden[world, slots[:, 0]],
            next_hidden=self.next_hidden[world, slots[:, 0]],
            valid=valid, loss_mask=loss_mask.astype(np.float32), burn_in=burn,
            episode=np.where(valid, episode, -1), teacher=take(self.teacher),
            teacher_mask=take(self.teacher_mask))
