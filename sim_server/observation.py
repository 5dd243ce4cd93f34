"""The observation of each UAV (paper section IV.B plus the targets), and its named layout.

Per agent i, in this order (positions are horizontal ENU, kilometres):

| field          | size      | unit    | meaning                                               |
|----------------|-----------|---------|-------------------------------------------------------|
| `self_vel`     | 2         | 1/v_max | own east/north velocity divided by v_max              |
| `self_pos`     | 2         | km      | own position relative to the area centre              |
| `other_rel`    | 2 (N - 1) | km      | other UAVs' positions minus own, in UAV order, skip i  |
| `radar_rel`    | 2 R       | km      | radar positions minus own                             |
| `target_rel`   | 2 T       | km      | target positions minus own                            |
| `target_found` | T         | flag    | 1 where the target has been found this episode        |
"""

from __future__ import annotations

import numpy as np

from acs_bridge.engine import ObservationField
from sim_server.sensors import relative_geometry

KM = 1_000.0


def observation_fields(n: int, r: int, t: int) -> tuple[ObservationField, ...]:
    """The named layout for N UAVs, R radars and T targets."""
    return (
        ObservationField("self_vel", 2, "1/v_max", "own east/north velocity over v_max"),
        ObservationField("self_pos", 2, "km", "own east/north position from the area centre"),
        ObservationField("other_rel", 2 * (n - 1), "km",
                         "other UAVs' east/north positions minus own, in UAV order"),
        ObservationField("radar_rel", 2 * r, "km", "radar east/north positions minus own"),
        ObservationField("target_rel", 2 * t, "km", "target east/north positions minus own"),
        ObservationField("target_found", t, "flag", "1 where the target was already found"),
    )


class ObservationBuilder:
    """Fills the (K, N, D) observation array from the batched world state."""

    def __init__(self, n: int, r: int, t: int, v_max: float) -> None:
        self.v_max = v_max
        self.others = np.array([[j for j in range(n) if j != i] for i in range(n)],
                               dtype=np.intp).reshape(n, n - 1)
        m = n + r + t
        self._others_flat = (np.arange(n)[:, None] * m + self.others).ravel()
        sizes = [f.size for f in observation_fields(n, r, t)]
        self.slices = np.cumsum([0, *sizes])
        self.size = int(self.slices[-1])

    def build(self, pos: np.ndarray, vel: np.ndarray, radar_xy: np.ndarray,
              target_xy: np.ndarray, found: np.ndarray) -> np.ndarray:
        """Observations from positions (K,N,2) m, velocities (K,N,2), radars, targets, flags."""
        if not all(a.dtype == np.float64 for a in (pos, radar_xy, target_xy)):
            return self._build_direct(pos, vel, radar_xy, target_xy, found)
        return self.from_geometry(pos, vel, relative_geometry(pos, radar_xy, target_xy).rel,
                                  found)

    def _build_direct(self, pos: np.ndarray, vel: np.ndarray, radar_xy: np.ndarray,
                      target_xy: np.ndarray, found: np.ndarray) -> np.ndarray:
        """:meth:`build` for positions that are not float64 (differences in their own dtype)."""
        k, n, _ = pos.shape
        s = self.slices
        obs = np.empty((k, n, self.size), dtype=np.float32)
        own = pos[:, :, None, :]
        obs[..., s[0]:s[1]] = vel / self.v_max
        obs[..., s[1]:s[2]] = pos / KM
        obs[..., s[2]:s[3]] = ((pos[:, self.others] - own) / KM).reshape(k, n, -1)
        obs[..., s[3]:s[4]] = ((radar_xy[:, None] - own) / KM).reshape(k, n, -1)
        obs[..., s[4]:s[5]] = ((target_xy[:, None] - own) / KM).reshape(k, n, -1)
        obs[..., s[5]:s[6]] = found[:, None, :]
        return obs

    def from_geometry(self, pos: np.ndarray, vel: np.ndarray, rel: np.ndarray,
                      found: np.ndarray) -> np.ndarray:
        """Observations from positions, velocities, the relative positions ``rel``
        (K, N, N + R + T, 2) of :func:`~sim_server.sensors.relative_geometry`, and flags.

        Every value is the float64 ``(other - own) / KM`` rounded once to float32, as in
        :meth:`build`; only the order of the work differs (all differences come in one array).
        """
        k, n, _ = pos.shape
        s = self.slices
        obs = np.empty((k, n, self.size), dtype=np.float32)
        _divide_into(obs[..., s[0]:s[1]], vel, self.v_max)
        _divide_into(obs[..., s[1]:s[2]], pos, KM)
        others = np.take(rel.reshape(k, -1, 2), self._others_flat, axis=1)
        _divide_into(obs[..., s[2]:s[3]], others.reshape(k, n, -1), KM)
        _divide_into(obs[..., s[3]:s[5]], rel[:, :, n:].reshape(k, n, -1), KM)
        obs[..., s[5]:s[6]] = found[:, None, :]
        return obs


def _divide_into(out: np.ndarray, values: np.ndarray, divisor: float) -> None:
    """``out[...] = values / divisor``: divided in float64, then rounded once to ``out``'s dtype."""
    np.divide(values, divisor, out=out, dtype=np.float64, casting="unsafe")
