"""The built-in ACS-like engine (``--engine acs-like``), built from a TOML scenario."""

from __future__ import annotations

from sim_server.config import load_scenario
from sim_server.engine import AcsEngine


def make_engine(scenario: str, agents: int | None, worlds: int,
                kernel: str | None = None) -> AcsEngine:
    """:class:`AcsEngine` on a built-in scenario name or TOML path, stepped by ``kernel``
    (``sim_server.kernels``; None: numba where available)."""
    return AcsEngine(load_scenario(scenario, agents=agents), n_worlds=worlds, kernel=kernel)
