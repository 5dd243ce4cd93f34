"""A TorchRL actor as a plain torch module, traced to TorchScript for our evaluation.

TorchRL's actors are TensorDict modules that build a distribution on every call; flying one
deterministically means its ``deterministic_sample``. For the two squashed distributions of
the multi-agent tutorials that is a closed form, which :class:`TanhBoxActor` computes with
torch alone from the actor's network:

- ``TanhNormal`` (MAPPO): the network's output is split into ``loc, scale`` and the action is
  ``centre + radius * safe_tanh(loc)``, with ``centre, radius`` the centre and half-width of the
  action box;
- ``TanhDelta`` (MADDPG): the action is ``centre + radius * safe_tanh(param + radius + low)``:
  TorchRL 0.15 shifts the parameter by ``(high - low) / 2 + low`` before the tanh when the
  box is not [-1, 1], and the exported actor reproduces that as it is.

``safe_tanh`` is TorchRL's ``tanh`` clamped to ``1 - resolution`` of float32. The trainer
checks the traced module against TorchRL's own deterministic policy on real observations
before it writes the file (``study.peers.recipes``), so a TorchRL change cannot slip past.
"""

from __future__ import annotations

import torch
from torch import nn

from agents.pilots.external import quiet_jit

TANH_LIMIT = 1.0 - torch.finfo(torch.float32).resolution
"""TorchRL's safe tanh clamps to this (``SafeTanhTransform``)."""


class TanhBoxActor(nn.Module):
    """``net``'s first ``size`` outputs, shifted by ``shift``, squashed into ``[low, high]``.

    ``net`` maps ``(..., N, D)`` observations to ``(..., N, >= size)``; ``low``, ``high`` and
    ``shift`` broadcast against ``(N, size)``.
    """

    def __init__(self, net: nn.Module, low: torch.Tensor, high: torch.Tensor, size: int,
                 shift: torch.Tensor | None = None) -> None:
        super().__init__()
        self.net, self.size = net, size
        self.register_buffer("centre", ((high + low) / 2).float())
        self.register_buffer("radius", ((high - low) / 2).float())
        self.register_buffer("shift", torch.zeros_like(self.centre) if shift is None
                             else shift.float())

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """(..., N, D) observations -> (..., N, size) actions inside the box."""
        x = self.net(obs).narrow(-1, 0, self.size) + self.shift   # traces for any batch
        return self.centre + self.radius * torch.tanh(x).clamp(-TANH_LIMIT, TANH_LIMIT)


def trace(actor: nn.Module, example: torch.Tensor) -> torch.jit.ScriptModule:
    """``actor`` traced on ``example`` observations ``(N, D)``; it also takes ``(K, N, D)``."""
    actor = actor.eval()
    with torch.no_grad(), quiet_jit():
        traced = torch.jit.trace(actor, example.float(), check_trace=False)
    with torch.no_grad():
        batched = traced(example.float().expand(2, *example.shape))
        direct = actor(example.float().expand(2, *example.shape))
    if not torch.equal(batched, direct):
        raise RuntimeError("the traced actor does not follow a batch of worlds")
    return traced

