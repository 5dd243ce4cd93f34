"""Actor and critic networks of MADDPG and fast-MARDPG (paper, section V).

- :class:`Actor`: one agent's observation -> 64 ReLU -> 64 ReLU -> tanh action.
- :class:`RecurrentActor`: the input layer, then an LSTM, then the same 2 x 64 ReLU layers
  and tanh output; it sees one observation per step and carries ``(h, c)``.
- :class:`Critic`: the centralised critic of one agent, Q(all observations, all actions).

These are one agent's networks; learners run all N agents' at once as the batched modules of
:mod:`agents.learn.batched`, which keep these modules' parameter names and initialisation.

Recurrent states have two forms. Inside torch they are what ``nn.LSTM`` takes, a pair
``(h, c)`` of ``(1, B, H)`` tensors. Outside (acting loops, replay buffers, checkpoints) one
agent's state is a single ``(B, 2, H)`` array, h then c: :func:`pack_state` and
:func:`unpack_state` convert. The zero state is the state at the start of an episode.
"""

from __future__ import annotations

import torch
from torch import nn

from agents.learn.action_map import ACTION_SIZE

LSTMState = tuple[torch.Tensor, torch.Tensor]
"""``(h, c)``, each ``(1, B, H)``, as ``nn.LSTM`` takes and returns them."""


def _mlp(n_in: int, hidden: int, n_out: int) -> nn.Sequential:
    """n_in -> hidden ReLU -> hidden ReLU -> n_out (linear)."""
    return nn.Sequential(nn.Linear(n_in, hidden), nn.ReLU(),
                         nn.Linear(hidden, hidden), nn.ReLU(),
                         nn.Linear(hidden, n_out))


def pack_state(state: LSTMState) -> torch.Tensor:
    """``(h, c)`` of ``(1, B, H)`` -> one ``(B, 2, H)`` tensor."""
    h, c = state
    return torch.stack([h[0], c[0]], dim=1)


def unpack_state(packed: torch.Tensor) -> LSTMState:
    """One ``(B, 2, H)`` tensor -> ``(h, c)`` of ``(1, B, H)``, contiguous."""
    if packed.dim() != 3 or packed.shape[1] != 2:
        raise ValueError(f"packed LSTM state must be (B, 2, H), got {tuple(packed.shape)}")
    return packed[:, 0].unsqueeze(0).contiguous(), packed[:, 1].unsqueeze(0).contiguous()


class Actor(nn.Module):
    """Deterministic feed-forward policy of one agent: obs -> 64 ReLU -> 64 ReLU -> tanh(3)."""

    def __init__(self, obs_size: int, action_size: int = ACTION_SIZE, hidden: int = 64) -> None:
        super().__init__()
        self.obs_size = obs_size
        self.action_size = action_size
        self.net = _mlp(obs_size, hidden, action_size)

    def preactivation(self, obs: torch.Tensor) -> torch.Tensor:
        """(..., D) observations -> (..., A) outputs before the tanh."""
        return self.net(obs)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """(..., D) observations -> (..., A) actions in [-1, 1]."""
        return torch.tanh(self.preactivation(obs))


class RecurrentActor(nn.Module):
    """fast-MARDPG policy of one agent: Linear+ReLU -> LSTM -> 64 ReLU -> 64 ReLU -> tanh(3).

    ``forward(obs_seq, hidden)`` runs a (B, T, D) batch of observation sequences from the
    state ``hidden`` (``None``: the zero state of an episode start) and returns the (B, T, A)
    actions and the state after the last step. Acting is the case T = 1, one frame at a time.
    """

    def __init__(self, obs_size: int, action_size: int = ACTION_SIZE, hidden: int = 64,
                 lstm_hidden: int = 64) -> None:
        super().__init__()
        self.obs_size = obs_size
        self.action_size = action_size
        self.lstm_hidden = lstm_hidden
        self.inp = nn.Sequential(nn.Linear(obs_size, hidden), nn.ReLU())
        self.lstm = nn.LSTM(hidden, lstm_hidden)   # time-major: see features
        self.head = _mlp(lstm_hidden, hidden, action_size)

    def initial_state(self, batch: int) -> LSTMState:
        """The zero ``(h, c)`` for ``batch`` sequences (the state at an episode start)."""
        p = next(self.parameters())
        zeros = torch.zeros(1, batch, self.lstm_hidden, dtype=p.dtype, device=p.device)
        return zeros, zeros.clone()

    def features(self, obs_seq: torch.Tensor,
                 hidden: LSTMState | None = None) -> tuple[torch.Tensor, LSTMState]:
        """(B, T, D) sequences -> the (B, T, lstm_hidden) LSTM outputs, and the final state;
        ``head`` of them is :meth:`preactivation` (a caller that needs the outputs of only
        some steps applies ``head`` to those alone, as fast-MARDPG's update does).

        The LSTM runs time-major, (T, B, ...), the layout its CPU kernel works in, rather
        than transposing batch-major tensors around it (measurably cheaper in training); the
        outputs come back as a (B, T, H) view."""
        if obs_seq.dim() != 3:
            raise ValueError(f"obs_seq must be (B, T, D), got {tuple(obs_seq.shape)}")
        if hidden is None:
            hidden = self.initial_state(obs_seq.shape[0])
        features, hidden = self.lstm(self.inp(obs_seq.transpose(0, 1)), hidden)
        return features.transpose(0, 1), hidden

    def preactivation(self, obs_seq: torch.Tensor,
                      hidden: LSTMState | None = None) -> tuple[torch.Tensor, LSTMState]:
        """(B, T, D) sequences -> (B, T, A) outputs before the tanh, and the final state."""
        features, hidden = self.features(obs_seq, hidden)
        return self.head(features), hidden

    def forward(self, obs_seq: torch.Tensor,
                hidden: LSTMState | None = None) -> tuple[torch.Tensor, LSTMState]:
        """(B, T, D) sequences -> (B, T, A) actions in [-1, 1], and the final state."""
        pre, hidden = self.preactivation(obs_seq, hidden)
        return torch.tanh(pre), hidden


class Critic(nn.Module):
    """Centralised Q of one agent: (all N observations, all N actions) -> 64 -> 64 -> Q.

    ``extra_inputs`` widens the first layer for features a caller appends to the joint
    input (a shared critic's one-hot agent id, :mod:`agents.learn.batched`); ``forward``
    takes none.
    """

    def __init__(self, n_agents: int, obs_size: int, action_size: int = ACTION_SIZE,
                 hidden: int = 64, extra_inputs: int = 0) -> None:
        super().__init__()
        self.n_agents = n_agents
        self.obs_size = obs_size
        self.action_size = action_size
        self.net = _mlp(n_agents * (obs_size + action_size) + extra_inputs, hidden, 1)

    def forward(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """(B, N, D) observations and (B, N, A) actions -> (B,) values."""
        batch = obs.shape[0]
        joint = torch.cat([obs.reshape(batch, -1), actions.reshape(batch, -1)], dim=-1)
        return self.net(joint).squeeze(-1)
