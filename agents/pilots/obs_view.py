"""Named access to observation vectors, from the layout the server publishes in ``info``.

Agents never hard-code slices: ``view.get(obs, "target_rel")`` returns the field's values
with the leading batch dimensions kept.
"""

from __future__ import annotations

import numpy as np

from acs_bridge.engine import EngineInfo


class ObservationView:
    """Slices of an observation vector by field name."""

    def __init__(self, info: EngineInfo) -> None:
        self.slices: dict[str, slice] = {}
        start = 0
        for f in info.observation:
            self.slices[f.name] = slice(start, start + f.size)
            start += f.size
        self.size = start

    def get(self, obs: np.ndarray, name: str) -> np.ndarray:
        """The values of field ``name`` from (..., D) observations."""
        if name not in self.slices:
            raise KeyError(f"observation has no field {name!r}; it has {list(self.slices)}")
        return obs[..., self.slices[name]]

    def pairs(self, obs: np.ndarray, name: str) -> np.ndarray:
        """A field of 2-D vectors as (..., M, 2)."""
        values = self.get(obs, name)
        return values.reshape(*values.shape[:-1], -1, 2)
