"""The built-in families' observations in vectorised numpy, kept as the tests' oracle.

The engine observes through each family's one compiled ``observe`` (both kernels); these
builders compute the same layouts another way (gathers, reshapes and whole-array divisions), as
the numpy kernel once did, so ``tests/test_families.py`` can check the compiled functions
value for value. Every position value is the float64 ``(other - own) / KM`` rounded once to
float32.
"""

from __future__ import annotations

import numpy as np

from sim_server.config import Scenario
from sim_server.families import wargame
from sim_server.sensors import Geometry, squared_range

KM = 1_000.0
"""Metres per kilometre."""


def _divide_into(out: np.ndarray, values: np.ndarray, divisor: float) -> None:
    """``out[...] = values / divisor``, divided in float64, then rounded once to ``out``'s dtype."""
    np.divide(values, divisor, out=out, dtype=np.float64, casting="unsafe")


def wargame_observation(scenario: Scenario, pos: np.ndarray, vel: np.ndarray,
                        geometry: Geometry, found: np.ndarray) -> np.ndarray:
    """(K, N, D) float32: family ``wargame``'s observation of the state."""
    k, n, _ = pos.shape
    m = geometry.rel.shape[2]
    others = np.array([[j for j in range(n) if j != i] for i in range(n)],
                      dtype=np.intp).reshape(n, n - 1)
    others_flat = (np.arange(n)[:, None] * m + others).ravel()
    s = np.cumsum([0, *(f.size for f in wargame.observation_fields(scenario))])
    obs = np.empty((k, n, int(s[-1])), dtype=np.float32)
    rel = geometry.rel
    _divide_into(obs[..., s[0]:s[1]], vel, scenario.uav.v_max)
    _divide_into(obs[..., s[1]:s[2]], pos, KM)
    gathered = np.take(rel.reshape(k, -1, 2), others_flat, axis=1)
    _divide_into(obs[..., s[2]:s[3]], gathered.reshape(k, n, -1), KM)
    _divide_into(obs[..., s[3]:s[5]], rel[:, :, n:].reshape(k, n, -1), KM)
    obs[..., s[5]:s[6]] = found[:, None, :]
    return obs


def wargame_po_observation(scenario: Scenario, pos: np.ndarray, vel: np.ndarray,
                           geometry: Geometry, found: np.ndarray) -> np.ndarray:
    """(K, N, D) float32: family ``wargame_po``'s observation (far radars zeroed, flags)."""
    full = wargame_observation(scenario, pos, vel, geometry, found)
    k, n, _ = full.shape
    r = scenario.radar.count
    names = [f.name for f in wargame.observation_fields(scenario)]
    s = np.cumsum([0, *(f.size for f in wargame.observation_fields(scenario))])
    at = names.index("radar_rel")
    radar_cols = slice(int(s[at]), int(s[at + 1]))
    bound = squared_range(scenario.family.options.radar_sensing_range_m)
    seen = geometry.d2[:, :, n:n + r] <= bound
    radar = full[..., radar_cols].reshape(k, n, r, 2)
    masked = np.where(seen[..., None], radar, np.float32(0.0)).reshape(k, n, -1)
    return np.concatenate((full[..., :radar_cols.start], masked, seen.astype(np.float32),
                           full[..., radar_cols.stop:]), axis=-1)


ORACLES = {"wargame": wargame_observation, "wargame_po": wargame_po_observation}
"""Built-in family name -> its oracle."""
