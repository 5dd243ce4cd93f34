"""An optimiser's state over stacked parameters, split into per-agent states and back.

A learner's batched networks (:mod:`agents.learn.batched`) have one optimiser over
parameters stacked along a leading group axis; checkpoints keep one optimiser state per
agent's network, the layout they had when every network had its own optimiser. Adam's
state is elementwise (``exp_avg``, ``exp_avg_sq``) plus a step count every agent shares, so
the two layouts hold the same numbers: :func:`split_state` slices the stacked one (into the
per-agent optimisers' own state dicts),
:func:`join_state` stacks per-agent ones (which must agree on the step count and settings).
The parameters are numbered alike in both, since a batched network registers its stacked
parameters in the per-agent network's order.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any

import torch
from torch import nn


def _split_value(value: Any, g: int) -> Any:
    if isinstance(value, torch.Tensor):
        return value[g].clone() if value.dim() > 0 else value.clone()
    return copy.deepcopy(value)


def split_state(state: dict[str, Any], modules: list[nn.Module],
                make: Callable[[list[nn.Parameter]], torch.optim.Optimizer]
                ) -> list[dict[str, Any]]:
    """An optimiser state dict over stacked parameters -> one per group's module of
    ``modules`` (:meth:`~agents.learn.batched.Batched.agent`), each the state dict that
    the optimiser ``make`` builds over that module's parameters holds with its slice of the
    state (so a checkpoint pickles as the per-agent optimisers' did)."""
    out = []
    for g, module in enumerate(modules):
        params = list(module.parameters())
        optimizer = make(params)
        for index, entry in state["state"].items():
            optimizer.state[params[index]] = {key: _split_value(value, g)
                                              for key, value in entry.items()}
        for group, saved in zip(optimizer.param_groups, state["param_groups"], strict=True):
            for key, value in saved.items():
                if key != "params" and group[key] != value:   # settings changed since
                    group[key] = copy.deepcopy(value)
        out.append(optimizer.state_dict())
    return out


def _join_values(key: str, values: list[Any]) -> Any:
    first = values[0]
    if isinstance(first, torch.Tensor) and first.dim() > 0:
        return torch.stack(values)
    if any(not _equal(v, first) for v in values[1:]):
        raise ValueError(f"optimiser states differ between agents in {key!r}")
    return first.clone() if isinstance(first, torch.Tensor) else first


def _equal(a: Any, b: Any) -> bool:
    if isinstance(a, torch.Tensor):
        return isinstance(b, torch.Tensor) and bool(torch.equal(a, b))
    return bool(a == b)


def join_state(states: list[dict[str, Any]]) -> dict[str, Any]:
    """Per-agent optimiser state dicts -> one over the stacked parameters; ``ValueError``
    where they disagree (step counts, settings, which parameters have state)."""
    if not states:
        raise ValueError("no optimiser states to join")
    groups = [s["param_groups"] for s in states]
    if any(g != groups[0] for g in groups[1:]):
        raise ValueError("optimiser settings differ between agents")
    indices = [sorted(s["state"]) for s in states]
    if any(i != indices[0] for i in indices[1:]):
        raise ValueError("optimiser states differ between agents in their parameters")
    joined = {}
    for index in indices[0]:
        entries = [s["state"][index] for s in states]
        joined[index] = {key: _join_values(key, [e[key] for e in entries])
                         for key in entries[0]}
    return {"state": joined, "param_groups": copy.deepcopy(groups[0])}
