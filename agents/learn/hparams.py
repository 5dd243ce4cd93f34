"""Hyperparameters of every learner: one frozen dataclass, saved with each checkpoint.

Defaults follow section V of the paper where it gives a value (2 hidden layers of 64 ReLU units,
an LSTM after the actor's input layer, Adam with learning rate 0.01, gamma 0.95, batch 1024);
the rest (target smoothing, exploration, buffer, update schedule, recurrent windows) the paper
leaves open and the field docs say where each value comes from. Build one from a JSON-like
mapping with :meth:`Hyperparameters.from_dict`, which rejects unknown keys, and write it back
with :meth:`Hyperparameters.to_dict`. ``algo`` must name a learner of
:data:`agents.learn.registry.LEARNERS`; fields only some learners read say which.

How a policy flies (its decision interval, the radar shield, terminal homing) is not here:
it is :class:`~agents.learn.flight.FlightOptions`, stored beside these in checkpoints. The
options for learning from the radar-aware planner's demonstrations and parameter sharing
(:data:`OPTIONAL_FIELDS`, docs/training.md) are written by ``to_dict`` only when they differ
from their defaults, so the checkpoints, weights messages and ``hparams.json`` of runs that
do not use them stay byte for byte what they were; ``from_dict`` fills in a missing one with
its default.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from agents.learn.features import FEATURES
from agents.learn.registry import check_algo


@dataclass(frozen=True)
class Hyperparameters:
    """Everything that shapes a learner; immutable, validated on construction."""

    algo: str = "maddpg"
    """The learner, by its registry name: ``maddpg`` (feed-forward actors), ``mardpg``
    (fast-MARDPG: LSTM actors, Algorithm 1), or any other of ``agents.learn.registry``."""
    hidden: int = 64
    """Units of each of the 2 hidden ReLU layers of actors and critics (paper: 64)."""
    lstm_hidden: int = 64
    """Size of the recurrent actor's LSTM state (h and c each); unused by ``maddpg``."""
    lr_actor: float = 0.01
    """Adam learning rate of the actors (paper: 0.01 for the networks, not split by role)."""
    lr_critic: float = 0.01
    """Adam learning rate of the critics (paper: 0.01)."""
    gamma: float = 0.95
    """Discount factor of the TD target, eq. (4) (paper: 0.95)."""
    batch_size: int = 1024
    """Training steps per update (paper: 1024): transitions for ``maddpg``; for ``mardpg``
    ``batch_size // seq_len`` windows of ``seq_len`` loss-carrying steps, so that an update
    costs about the same (the learner's ``samples_per_update``)."""
    tau: float = 0.01
    """Soft target update ``theta' <- tau theta + (1 - tau) theta'`` after every update
    (Algorithm 1, line 29; 0.01 as in the original MADDPG code)."""
    noise_std: float = 0.3
    """Exploration: std of the Gaussian added to each action component (in [-1, 1] action
    units, then clipped) at acting step 0. Independent Gaussian noise rather than an
    Ornstein-Uhlenbeck process: with K worlds acting in lockstep it needs no per-world noise
    state, and it explores as well as OU in DDPG-family methods (TD3 paper)."""
    noise_std_final: float = 0.05
    """Exploration std reached after ``noise_decay_steps`` and kept afterwards."""
    noise_decay_steps: int = 100_000
    """Acting steps (ticks) over which the std decays linearly to ``noise_std_final``."""
    buffer_size: int = 200_000
    """Replay capacity in transitions (all worlds together). A recurrent step also stores
    two LSTM states, ~3 KB for 3 agents at ``lstm_hidden`` 64: 200k steps ~ 0.7 GB."""
    warmup_steps: int = 2048
    """Transitions to collect before the first update (the paper fills the buffer until
    at least a batch is available)."""
    update_every: int = 1
    """Ticks (one frame of all K worlds) between update rounds; 1 updates online at every
    tick, during the episode (the "fast" of fast-MARDPG)."""
    updates_per_step: int = 1
    """Gradient updates (each: every critic, every actor, target smoothing) per round."""
    seq_len: int = 8
    """``mardpg``: steps per training window that carry a loss (truncated BPTT length)."""
    burn_in: int = 4
    """``mardpg``: steps before each window, within the same episode, that only refresh the
    stored (stale) LSTM state and carry no loss (R2D2-style); 0 trusts the stored state."""
    grad_clip: float = 0.5
    """Max global gradient norm per network and update (0.5 as in the original MADDPG code);
    0 disables clipping."""
    action_reg: float = 1e-3
    """Weight of the mean squared pre-tanh actor output in the actor loss. The direction's
    norm is free (only its angle reaches the engine), so without it the tanh drifts into
    saturation, where directions stick to the diagonals and gradients vanish."""
    seed: int = 0
    """Seed of the network initialisation (and what a trainer should seed its Generators with)."""
    demo_worlds: int = 0
    """Demonstrations: while training, the first ``demo_worlds`` worlds of every simulation
    are flown by the radar-aware planner (``agents.pilots.planner``) instead of the actors,
    and their transitions are marked as demonstrations in the replay buffer (DDPGfD-style
    replay seeding, kept up for the whole run). 0: none. Evaluation never uses the planner."""
    bc_weight: float = 0.0
    """Weight of the behaviour-cloning term added to every actor's loss: the mean squared
    difference between the actor's canonical action and the demonstrated one, over the
    demonstration samples of the batch (Nair et al. 2018). 0: off. Needs ``demo_worlds``."""
    bc_q_filter: bool = False
    """Keep the behaviour-cloning term only on demonstration samples where the critic values
    the demonstrated action above the actor's (the Q-filter of Nair et al. 2018)."""
    teacher_shield_m: float = 0.0
    """Teacher distillation (``agents.pilots.teacher``): with this margin > 0, the trainer asks
    the radar shield (version 2) what it would have flown instead of every command the actors
    flew, and where it would have turned the heading, the actor's loss pulls its action toward
    the shield's (a DAgger-style label on the states the actors visit). The agent still flies
    the actors alone: the shield teaches, it never flies. 0: off."""
    teacher_homing_m: float = 0.0
    """Teacher distillation of terminal homing: within this distance of its nearest unfound
    target, the label is straight at it (inside the teaching shield, when on). 0: off."""
    teacher_weight: float = 1.0
    """Weight of the teacher's term in each actor's loss: ``teacher_weight * mean over the
    corrected samples of |mu_i(o_i) - a_teacher|^2`` (``agents.learn.updates.cloning_loss``),
    beside a Q term divided by its batch's mean ``|Q|`` (TD3+BC's normalisation), so the
    weight means the same whatever the reward's scale."""
    actor_features: str = "raw"
    """What each actor sees and the frame of its direction (``agents.learn.features``):
    ``raw``, the observation as sent and an east/north direction (the paper); ``ego``, the
    UAV's own frame: relative positions as unit vectors turned into its heading frame plus
    log-distances, and a direction relative to its heading. The critics see the raw
    observation either way."""
    share_params: bool = False
    """One actor and one critic shared by all N agents (homogeneous UAVs) instead of one of
    each per agent: each agent's input ends in its one-hot id (the actor's observation, the
    critic's joint input), and every update trains the shared networks on all N agents'
    samples, N times the data of one agent's network, on the mean of their losses. Each
    agent still has its own LSTM state (``mardpg``). Off: one network per agent, as in the
    paper."""

    def __post_init__(self) -> None:
        check_algo(self.algo)
        positive = ("hidden", "lstm_hidden", "batch_size", "buffer_size", "update_every",
                    "updates_per_step", "seq_len", "noise_decay_steps")
        for name in positive:
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        for name in ("lr_actor", "lr_critic"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("noise_std", "noise_std_final", "warmup_steps", "burn_in", "grad_clip",
                     "action_reg", "seed"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if not 0 < self.gamma <= 1:
            raise ValueError(f"gamma must be in (0, 1], got {self.gamma}")
        if not 0 < self.tau <= 1:
            raise ValueError(f"tau must be in (0, 1], got {self.tau}")
        if self.demo_worlds < 0 or self.bc_weight < 0:
            raise ValueError(f"demo_worlds and bc_weight must be >= 0, got "
                             f"{self.demo_worlds} and {self.bc_weight}")
        if self.actor_features not in FEATURES:
            raise ValueError(f"actor_features must be one of {FEATURES}, "
                             f"got {self.actor_features!r}")
        for name in ("teacher_shield_m", "teacher_homing_m", "teacher_weight"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value}")
        if self.teaches and (self.demo_worlds or self.bc_weight):
            raise ValueError("teacher distillation and planner demonstrations are exclusive: "
                             "set teacher_* or demo_worlds/bc_weight, not both")
        if (self.bc_weight > 0 or self.bc_q_filter) and self.demo_worlds == 0:
            raise ValueError("bc_weight and bc_q_filter learn from demonstrations: "
                             "set demo_worlds >= 1 too")

    @property
    def teaches(self) -> bool:
        """Whether a teacher labels the actors' transitions (``teacher_shield_m`` or
        ``teacher_homing_m`` set, with a positive ``teacher_weight``)."""
        return (self.teacher_shield_m > 0 or self.teacher_homing_m > 0) and \
            self.teacher_weight > 0

    def exploration_std(self, step: int) -> float:
        """Gaussian exploration std at acting step ``step`` (linear decay, then constant)."""
        frac = max(step, 0) / self.noise_decay_steps
        if frac >= 1.0:
            return self.noise_std_final
        return self.noise_std + frac * (self.noise_std_final - self.noise_std)

    def to_dict(self) -> dict[str, Any]:
        """The fields as a plain JSON-serialisable dict, those of :data:`OPTIONAL_FIELDS`
        only where they differ from their defaults (see the module doc)."""
        out = dataclasses.asdict(self)
        for name in OPTIONAL_FIELDS:
            if out[name] == _DEFAULTS[name]:
                del out[name]
        return out

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> Hyperparameters:
        """Build from a mapping; missing keys take defaults, unknown keys raise ``ValueError``.

        Types are checked against the defaults: an int is accepted where a float is expected,
        a bool is never accepted as a number.
        """
        fields = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - set(fields))
        if unknown:
            raise ValueError(f"unknown hyperparameter(s) {unknown}; known: {sorted(fields)}")
        clean: dict[str, Any] = {}
        for name, value in values.items():
            clean[name] = _coerce(name, value, type(fields[name].default))
        return cls(**clean)


OPTIONAL_FIELDS = ("demo_worlds", "bc_weight", "bc_q_filter", "teacher_shield_m",
                   "teacher_homing_m", "teacher_weight", "actor_features", "share_params")
"""Fields that :meth:`Hyperparameters.to_dict` leaves out while they keep their defaults."""
_DEFAULTS = {f.name: f.default for f in dataclasses.fields(Hyperparameters)}


def _coerce(name: str, value: Any, kind: type) -> Any:
    """Check ``value`` against the field's type; widen int to float."""
    ok = isinstance(value, kind) and (kind is bool or not isinstance(value, bool))
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if not ok:
        raise ValueError(f"hyperparameter {name!r} must be {kind.__name__}, "
                         f"got {type(value).__name__} {value!r}")
    return value
