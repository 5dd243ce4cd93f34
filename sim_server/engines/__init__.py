"""Engines that ``acs-server --engine NAME`` can serve, by name.

Every engine module exposes ``make_engine(scenario, agents, worlds) -> Engine``: ``scenario``
is a scenario name or file the engine understands, ``agents`` overrides its UAV count (``None``:
the scenario's), ``worlds`` is K. It raises ``sim_server.config.ScenarioError`` or
``ValueError`` with a clear message for input it cannot serve. Modules are imported only when
their engine is asked for, so an engine's optional dependency costs nothing to the others.
An engine's name here is its ``info.engine`` (the name kept in checkpoints), so a checkpoint
says which engine to serve it on.
"""

from __future__ import annotations

import importlib
import inspect
import warnings

from acs_bridge.engine import Engine

ENGINES: dict[str, str] = {
    "acs-like": "sim_server.engines.builtin",
    "mpe": "sim_server.engines.mpe_engine",
    "jsbsim": "sim_server.engines.jsbsim_engine",
    "bluesky": "sim_server.engines.bluesky_engine",
}
"""Engine name (its ``info.engine``) -> module holding its ``make_engine``."""

DEFAULT_ENGINE = "acs-like"
"""The built-in ACS-like engine."""

DEPRECATED_NAMES: dict[str, str] = {"acs": "acs-like"}
"""Old engine names still accepted, with a warning, -> the name to use instead."""


class UnknownEngineError(ValueError):
    """``--engine`` named no engine of :data:`ENGINES`."""


def deprecation_note(name: str) -> str | None:
    """The warning for a deprecated engine name, or None if ``name`` is not deprecated."""
    if name not in DEPRECATED_NAMES:
        return None
    return (f"engine name {name!r} is deprecated and will be removed; "
            f"use {DEPRECATED_NAMES[name]!r}")


def canonical_name(name: str) -> str:
    """``name``, or the engine a deprecated name stands for (warning with ``FutureWarning``)."""
    note = deprecation_note(name)
    if note is None:
        return name
    warnings.warn(note, FutureWarning, stacklevel=3)
    return DEPRECATED_NAMES[name]


def make_engine(name: str, scenario: str, agents: int | None, worlds: int,
                kernel: str | None = None) -> Engine:
    """Build engine ``name`` on ``scenario`` with ``agents`` UAVs and ``worlds`` worlds.

    ``kernel`` (``sim_server.kernels.KERNELS``; None: the engine's default) is passed on to
    engines whose ``make_engine`` takes it (the built-in one); others raise ``ValueError``.
    """
    name = canonical_name(name)
    if name not in ENGINES:
        raise UnknownEngineError(f"unknown engine {name!r}; known: {sorted(ENGINES)}")
    module = importlib.import_module(ENGINES[name])
    if kernel is None:
        return module.make_engine(scenario, agents, worlds)
    if "kernel" not in inspect.signature(module.make_engine).parameters:
        raise ValueError(f"engine {name!r} has no kernel choice (--kernel is for acs-like)")
    return module.make_engine(scenario, agents, worlds, kernel=kernel)
