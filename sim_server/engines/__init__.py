"""Engines that ``acs-server --engine NAME`` can serve, by name.

Every engine module exposes ``make_engine(scenario, agents, worlds) -> Engine``: ``scenario``
is a scenario name or file the engine understands, ``agents`` overrides its UAV count (``None``:
the scenario's), ``worlds`` is K. It raises ``sim_server.config.ScenarioError`` or
``ValueError`` with a clear message for input it cannot serve. Modules are imported only when
their engine is asked for, so an engine's optional dependency costs nothing to the others.
"""

from __future__ import annotations

import importlib

from acs_bridge.engine import Engine

ENGINES: dict[str, str] = {
    "acs": "sim_server.engines.builtin",
    "mpe": "sim_server.engines.mpe_engine",
    "jsbsim": "sim_server.engines.jsbsim_engine",
}
"""Engine name -> module holding its ``make_engine``."""

DEFAULT_ENGINE = "acs"
"""The built-in ACS-like engine."""


class UnknownEngineError(ValueError):
    """``--engine`` named no engine of :data:`ENGINES`."""


def make_engine(name: str, scenario: str, agents: int | None, worlds: int) -> Engine:
    """Build engine ``name`` on ``scenario`` with ``agents`` UAVs and ``worlds`` worlds."""
    if name not in ENGINES:
        raise UnknownEngineError(f"unknown engine {name!r}; known: {sorted(ENGINES)}")
    module = importlib.import_module(ENGINES[name])
    return module.make_engine(scenario, agents, worlds)
