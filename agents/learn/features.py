"""What an actor sees of its observation, and the frame its direction is in.

``Hyperparameters.actor_features`` picks one of two views:

- ``raw`` (the paper's, the default): the observation vector as the engine sends it, and a
  direction in the world's east/north frame.
- ``ego``: the UAV's own frame. Every relative position (each field of 2-D vectors in km, but
  the UAV's own position) becomes a unit vector turned into the UAV's heading frame (forward,
  left) and ``log(1 + distance in km)``; the UAV's own velocity becomes its speed; every
  other field (its position in the area, flags) passes unchanged. The actor's direction is
  then meant in the same frame: (1, 0) flies on, (0, 1) turns left, and it is turned back
  into east/north before it is used (on the pre-activation, whose angle is what flies:
  :func:`~agents.learn.action_map.canonical`). Bearings become inputs the network reads
  almost directly instead of the ``atan2`` of small numbers it must approximate, which is
  what lets an actor approach a target precisely and keep its distance from a radar.

The view needs the observation layout (the engine's ``info.observation``: names, sizes,
units): :class:`EgoView` is built from it, and a learner with ``ego`` keeps it (checkpoints
record it in their meta, weights messages in their config). The critics always see the raw
observation.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import torch

FEATURES = ("raw", "ego")
"""What ``Hyperparameters.actor_features`` takes."""
VELOCITY = "self_vel"
"""The field the heading (and the speed) comes from."""
OWN_POSITION = "self_pos"
"""The field of 2-D km vectors that stays as it is (a position in the area, not a bearing)."""
NEAR_KM = 0.01
"""Distances are floored at 10 m, so a unit vector is defined everywhere."""


def layout_of(fields: Iterable[Any]) -> tuple[tuple[str, int, str], ...]:
    """(name, size, unit) of each observation field, from ``ObservationField`` objects, the
    dicts a checkpoint's meta records, or such triples."""
    out = []
    for f in fields:
        if isinstance(f, Mapping):
            out.append((str(f["name"]), int(f["size"]), str(f.get("unit", ""))))
        elif isinstance(f, tuple) and len(f) == 3:
            out.append((str(f[0]), int(f[1]), str(f[2])))
        else:
            out.append((f.name, int(f.size), f.unit))
    return tuple(out)


class EgoView:
    """The ``ego`` view of observations of one layout (see the module doc)."""

    def __init__(self, layout: Iterable[Any]) -> None:
        fields = layout_of(layout)
        start, self.keep, xs = 0, [], []
        velocity = None
        for name, size, unit in fields:
            if name == VELOCITY and size == 2:
                velocity = start
            elif unit == "km" and size % 2 == 0 and name != OWN_POSITION:
                xs += list(range(start, start + size, 2))
            else:
                self.keep += list(range(start, start + size))
            start += size
        if velocity is None:
            raise ValueError(f"the ego view needs a 2-D {VELOCITY!r} field, the observation "
                             f"has {[f[0] for f in fields]}")
        self.obs_size = start
        self.velocity = velocity
        self.xs = torch.tensor(xs, dtype=torch.long)
        self.keep_idx = torch.tensor(self.keep, dtype=torch.long)
        self.size = 1 + len(self.keep) + 3 * len(xs)
        """Features per agent."""

    def _heading(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        v = obs[..., self.velocity:self.velocity + 2]
        speed = torch.sqrt((v ** 2).sum(-1, keepdim=True) + 1e-12)
        return v[..., :1] / speed, v[..., 1:] / speed, speed

    def features(self, obs: torch.Tensor) -> torch.Tensor:
        """(..., D) observations -> (..., :attr:`size`) features in the UAV's frame."""
        cos, sin, speed = self._heading(obs)
        xs = self.xs.to(obs.device)
        x, y = obs[..., xs], obs[..., xs + 1]
        dist = torch.sqrt(x ** 2 + y ** 2 + NEAR_KM ** 2)
        ux, uy = x / dist, y / dist
        forward, left = cos * ux + sin * uy, cos * uy - sin * ux
        return torch.cat([speed, obs[..., self.keep_idx.to(obs.device)], forward, left,
                          torch.log1p(dist)], dim=-1)

    def to_world(self, pre: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
        """(..., 3) pre-activations whose direction is in the UAV's frame -> east/north."""
        cos, sin, _ = self._heading(obs)
        fwd, left = pre[..., 1:2], pre[..., 2:3]
        return torch.cat([pre[..., :1], cos * fwd - sin * left, sin * fwd + cos * left],
                         dim=-1)
