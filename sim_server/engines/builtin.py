"""The built-in ACS-like engine (``--engine acs``), built from a TOML scenario."""

from __future__ import annotations

from sim_server.config import load_scenario
from sim_server.engine import AcsEngine
from sim_server.tuning import LARGE_BATCH_UAVS, keep_freed_memory


def make_engine(scenario: str, agents: int | None, worlds: int) -> AcsEngine:
    """:class:`AcsEngine` on a built-in scenario name or TOML path."""
    loaded = load_scenario(scenario, agents=agents)
    if worlds * loaded.uav.count >= LARGE_BATCH_UAVS:
        keep_freed_memory()
    return AcsEngine(loaded, n_worlds=worlds)
