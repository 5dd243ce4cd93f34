"""The N agents' actors (or critics) as one module: their weights stacked, one call for all.

A batched module holds ``groups`` copies of a per-agent network of :mod:`agents.learn.networks`,
every parameter stacked along a leading group axis under the per-agent parameter's own name
(``net.0.weight`` of shape ``(G, 64, D)`` for the actors' ``(64, D)``), and runs all of them
in one call on inputs with a leading agent axis ``(N, ...)``:

- ``groups == N``: one network per agent (MADDPG's and fast-MARDPG's layout); agent ``i``'s
  rows go through network ``i``, in batched matrix products (``baddbmm``), which on the CPU
  compute each agent's rows as its own linear layer would, bit for bit (a layer of one
  output excepted, which runs per agent: :class:`BatchedLinear`);
- ``groups == 1``: one network shared by every agent (``Hyperparameters.share_params``); the
  N agents' rows are one batch of N times the rows, and each agent's input ends in its
  one-hot id (:func:`with_agent_ids`) so the shared network can still tell them apart.

The LSTM of the recurrent actor runs torch's own LSTM kernel (the oneDNN one on the CPU,
cuDNN on CUDA) once per group: a hand-written LSTM batched over agents was slower than the N
kernel calls (docs/benchmarks.md). With shared weights the agents fold into the batch and it
is one call.

Per-agent views keep the outside world per agent: :meth:`Batched.agent` builds group ``g``'s
network as the per-agent module (a copy) and :meth:`Batched.load_agents` stacks per-agent
state dicts in, which is how checkpoints stay in the per-agent layout they always had.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn
from torch.nn import functional

from agents.learn.action_map import ACTION_SIZE
from agents.learn.networks import Actor, Critic, LSTMState, RecurrentActor


def with_agent_ids(x: torch.Tensor) -> torch.Tensor:
    """(N, ..., F) inputs of N agents -> (N, ..., F + N): agent i's rows end in one-hot(i)."""
    n = x.shape[0]
    ids = torch.eye(n, dtype=x.dtype, device=x.device)
    ids = ids.reshape(n, *(1,) * (x.dim() - 2), n).expand(*x.shape[:-1], n)
    return torch.cat([x, ids], dim=-1)


SMALL_PRODUCT = 400
"""Multiply-adds per matrix below which torch's CPU ``baddbmm`` does not call BLAS."""


class _BatchedAffine(torch.autograd.Function):
    """``x @ W^T + b`` of G groups, (G, M, in) -> (G, M, out), with ``F.linear``'s gradients.

    The forward is one ``baddbmm``. The backward computes the weights' gradient as
    ``grad^T @ x``, the product ``F.linear``'s backward computes for a row-major weight,
    rather than the transpose ``(x^T @ grad)^T`` that ``baddbmm``'s own backward would: the
    same numbers, rounded as each agent's own layer rounds them."""

    @staticmethod
    def forward(ctx: Any, x: torch.Tensor, weight: torch.Tensor,
                bias: torch.Tensor) -> torch.Tensor:
        ctx.save_for_backward(x, weight)
        return torch.baddbmm(bias.unsqueeze(1), x, weight.transpose(1, 2))

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        x, weight = ctx.saved_tensors
        need_x, need_w, need_b = ctx.needs_input_grad
        return (torch.bmm(grad, weight) if need_x else None,
                torch.bmm(grad.transpose(1, 2), x) if need_w else None,
                grad.sum(dim=1) if need_b else None)


class BatchedLinear(nn.Module):
    """``groups`` linear layers: weight ``(G, out, in)``, bias ``(G, out)``, one call."""

    def __init__(self, groups: int, in_features: int, out_features: int) -> None:
        super().__init__()
        self.groups, self.in_features, self.out_features = groups, in_features, out_features
        self.weight = nn.Parameter(torch.empty(groups, out_features, in_features))
        self.bias = nn.Parameter(torch.empty(groups, out_features))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(G, ..., in) -> (G, ..., out), group g's rows through layer g; with one group,
        (N, ..., in) -> (N, ..., out), every row through the one layer.

        Two cases run group by group, as ``F.linear``, for each agent's rows to round as
        its own layer rounds them: a layer of one output (a critic's last), whose product
        torch computes as a matrix-vector product, and a product of fewer than
        :data:`SMALL_PRODUCT` multiply-adds per group (acting on one or two worlds), which
        torch's batched product computes in a plain loop. Every other case is one
        ``baddbmm``."""
        rows = x.reshape(self.groups, -1, self.in_features)
        small = rows.shape[1] * self.in_features * self.out_features < SMALL_PRODUCT
        if (self.out_features == 1 or small) and self.groups > 1:
            out = torch.stack([functional.linear(x_g, w_g, b_g) for x_g, w_g, b_g in zip(
                rows.unbind(0), self.weight.unbind(0), self.bias.unbind(0), strict=True)])
        else:
            out = _BatchedAffine.apply(rows, self.weight, self.bias)
        return out.reshape(*x.shape[:-1], self.out_features)


def batched_mlp(groups: int, n_in: int, hidden: int, n_out: int) -> nn.Sequential:
    """:func:`agents.learn.networks._mlp` of each of ``groups`` networks, batched."""
    return nn.Sequential(BatchedLinear(groups, n_in, hidden), nn.ReLU(),
                         BatchedLinear(groups, hidden, hidden), nn.ReLU(),
                         BatchedLinear(groups, hidden, n_out))


class BatchedLSTM(nn.Module):
    """``groups`` single-layer LSTMs (``nn.LSTM``'s parameters, stacked), time-major."""

    def __init__(self, groups: int, input_size: int, hidden_size: int) -> None:
        super().__init__()
        self.groups, self.hidden_size = groups, hidden_size
        gates = 4 * hidden_size
        self.weight_ih_l0 = nn.Parameter(torch.empty(groups, gates, input_size))
        self.weight_hh_l0 = nn.Parameter(torch.empty(groups, gates, hidden_size))
        self.bias_ih_l0 = nn.Parameter(torch.empty(groups, gates))
        self.bias_hh_l0 = nn.Parameter(torch.empty(groups, gates))

    def _weights(self, g: int) -> list[torch.Tensor]:
        return [self.weight_ih_l0[g], self.weight_hh_l0[g], self.bias_ih_l0[g],
                self.bias_hh_l0[g]]

    def _run(self, g: int, x: torch.Tensor, state: LSTMState) -> tuple[torch.Tensor,
                                                                        LSTMState]:
        """Group g's LSTM over (T, B, I) from ``state``: the op ``nn.LSTM`` itself calls."""
        out, h, c = torch.lstm(x, state, self._weights(g), True, 1, 0.0, self.training,
                               False, False)
        return out, (h, c)

    def forward(self, x: torch.Tensor, state: LSTMState) -> tuple[torch.Tensor, LSTMState]:
        """(N, T, B, I) inputs from (h, c) of (N, 1, B, H) -> (N, T, B, H) outputs and the
        final (h, c)."""
        n, t, b, _ = x.shape
        h, c = state
        if self.groups == 1:   # the agents fold into the batch of the one LSTM
            fold = x.transpose(0, 1).reshape(t, n * b, -1)
            out, (h, c) = self._run(0, fold, (h.transpose(0, 1).reshape(1, n * b, -1),
                                               c.transpose(0, 1).reshape(1, n * b, -1)))
            return (out.reshape(t, n, b, -1).transpose(0, 1),
                    (h.reshape(1, n, b, -1).transpose(0, 1),
                     c.reshape(1, n, b, -1).transpose(0, 1)))
        runs = [self._run(g, x[g], (h[g], c[g])) for g in range(self.groups)]
        return (torch.stack([r[0] for r in runs]),
                (torch.stack([r[1][0] for r in runs]), torch.stack([r[1][1] for r in runs])))


class Batched(nn.Module):
    """Base of the batched networks: ``groups`` networks (N, or 1 shared by the
    ``n_agents``, its inputs then ending in the agent id: ``agent_ids``), per-group views
    and loading per-agent weights."""

    def __init__(self, groups: int, n_agents: int, obs_size: int, action_size: int,
                 hidden: int, agent_ids: bool) -> None:
        super().__init__()
        self.groups, self.n_agents, self.agent_ids = groups, n_agents, agent_ids
        self.obs_size, self.action_size, self.hidden = obs_size, action_size, hidden

    def fresh(self) -> nn.Module:
        """One group's network as the per-agent module, freshly initialised (torch's
        default initialisation, drawing on the global torch RNG as its constructor does)."""
        raise NotImplementedError

    @property
    def id_inputs(self) -> int:
        """Input features a network gets besides the per-agent ones: N (the one-hot agent
        id) when shared, else 0."""
        return self.n_agents if self.agent_ids else 0

    def agent(self, g: int) -> nn.Module:
        """Group ``g``'s network as the per-agent module, holding a copy of its weights."""
        with torch.device("meta"):   # built without initialising (no RNG drawn)
            module = self.fresh()
        device = next(self.parameters()).device
        module = module.to_empty(device=device)
        module.load_state_dict({name: value[g] for name, value in self.state_dict().items()})
        return module

    def load_agents(self, states: list[dict[str, Any]]) -> None:
        """Stack ``groups`` per-agent state dicts (``agent(g).state_dict()``'s layout) into
        this module; ``ValueError`` if their number or a name or shape does not fit."""
        if len(states) != self.groups:
            raise ValueError(f"{len(states)} per-agent states for {self.groups} networks")
        with torch.device("meta"):
            template = self.fresh()
        for state in states:   # names and shapes checked against the per-agent module
            try:
                template.load_state_dict(state, assign=True)
            except RuntimeError as e:
                raise ValueError(str(e)) from e
        self.load_state_dict({name: torch.stack([s[name] for s in states])
                              for name in template.state_dict()})


class BatchedActor(Batched):
    """``groups`` :class:`~agents.learn.networks.Actor`: obs -> 64 ReLU -> 64 ReLU -> tanh."""

    def __init__(self, groups: int, n_agents: int, obs_size: int,
                 action_size: int = ACTION_SIZE, hidden: int = 64,
                 agent_ids: bool = False) -> None:
        super().__init__(groups, n_agents, obs_size, action_size, hidden, agent_ids)
        self.net = batched_mlp(groups, obs_size + self.id_inputs, hidden, action_size)

    def fresh(self) -> Actor:
        """One group's :class:`Actor` (its input includes the agent id when shared)."""
        return Actor(self.obs_size + self.id_inputs, self.action_size, self.hidden)

    def preactivation(self, obs: torch.Tensor) -> torch.Tensor:
        """(N, ..., D) observations of the N agents -> (N, ..., A) outputs before the tanh."""
        return self.net(with_agent_ids(obs) if self.agent_ids else obs)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """(N, ..., D) observations -> (N, ..., A) actions in [-1, 1]."""
        return torch.tanh(self.preactivation(obs))


class BatchedRecurrentActor(Batched):
    """``groups`` :class:`~agents.learn.networks.RecurrentActor`, sequences time-major."""

    def __init__(self, groups: int, n_agents: int, obs_size: int,
                 action_size: int = ACTION_SIZE, hidden: int = 64, lstm_hidden: int = 64,
                 agent_ids: bool = False) -> None:
        super().__init__(groups, n_agents, obs_size, action_size, hidden, agent_ids)
        self.lstm_hidden = lstm_hidden
        self.inp = nn.Sequential(BatchedLinear(groups, obs_size + self.id_inputs, hidden),
                                 nn.ReLU())
        self.lstm = BatchedLSTM(groups, hidden, lstm_hidden)
        self.head = batched_mlp(groups, lstm_hidden, hidden, action_size)

    def fresh(self) -> RecurrentActor:
        """One group's :class:`RecurrentActor` (its input includes the agent id when shared)."""
        return RecurrentActor(self.obs_size + self.id_inputs, self.action_size, self.hidden,
                              self.lstm_hidden)

    def features(self, obs_seq: torch.Tensor,
                 hidden: LSTMState) -> tuple[torch.Tensor, LSTMState]:
        """(N, T, B, D) sequences of the N agents from (h, c) of (N, 1, B, H) -> the
        (N, T, B, H) LSTM outputs and the final state (``head`` of them: the actions)."""
        if obs_seq.dim() != 4:
            raise ValueError(f"obs_seq must be (N, T, B, D), got {tuple(obs_seq.shape)}")
        x = with_agent_ids(obs_seq) if self.agent_ids else obs_seq
        return self.lstm(self.inp(x), hidden)

    def forward(self, obs_seq: torch.Tensor,
                hidden: LSTMState) -> tuple[torch.Tensor, LSTMState]:
        """(N, T, B, D) sequences -> (N, T, B, A) actions in [-1, 1], and the final state."""
        features, hidden = self.features(obs_seq, hidden)
        return torch.tanh(self.head(features)), hidden


class BatchedCritic(Batched):
    """``groups`` :class:`~agents.learn.networks.Critic`: Q_i(all obs, all actions)."""

    def __init__(self, groups: int, n_agents: int, obs_size: int,
                 action_size: int = ACTION_SIZE, hidden: int = 64,
                 agent_ids: bool = False) -> None:
        super().__init__(groups, n_agents, obs_size, action_size, hidden, agent_ids)
        self.net = batched_mlp(groups, n_agents * (obs_size + action_size) + self.id_inputs,
                               hidden, 1)

    def fresh(self) -> Critic:
        """One group's :class:`Critic` (its input ends in the agent id when shared)."""
        return Critic(self.n_agents, self.obs_size, self.action_size, self.hidden,
                      self.id_inputs)

    def forward(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Every agent's value of (B, N, C) observations and (B, N, A) actions, each either
        the same for all agents or one per agent, (N, B, N, ...) -> (N, B) values."""
        lead = torch.broadcast_shapes(obs.shape[:-2], actions.shape[:-2])
        joint = torch.cat([obs.expand(*lead, *obs.shape[-2:]).flatten(-2),
                           actions.expand(*lead, *actions.shape[-2:]).flatten(-2)], dim=-1)
        if joint.dim() == 2:   # one joint input, valued by every agent's critic
            joint = joint.expand(self.n_agents, *joint.shape)
        if self.agent_ids:
            joint = with_agent_ids(joint)
        return self.net(joint).squeeze(-1)


def unpack_states(packed: torch.Tensor) -> LSTMState:
    """(B, N, 2, H) per-agent states (h then c) -> (h, c) of (N, 1, B, H), contiguous."""
    if packed.dim() != 4 or packed.shape[2] != 2:
        raise ValueError(f"packed LSTM states must be (B, N, 2, H), got {tuple(packed.shape)}")
    return (packed[:, :, 0].transpose(0, 1).unsqueeze(1).contiguous(),
            packed[:, :, 1].transpose(0, 1).unsqueeze(1).contiguous())


def pack_states(state: LSTMState) -> torch.Tensor:
    """(h, c) of (N, 1, B, H) -> (B, N, 2, H), the inverse of :func:`unpack_states`."""
    h, c = state
    return torch.stack([h[:, 0], c[:, 0]], dim=2).transpose(0, 1)
