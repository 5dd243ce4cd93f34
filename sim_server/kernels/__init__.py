"""Compiled (numba) kernels of the built-in engine's step, and the choice between them.

``AcsEngine(..., kernel=...)`` and ``acs-server --kernel`` pick how a step is computed:

- ``"numpy"``: the reference implementation (``sim_server.dynamics``, ``sensors``, ``rewards``
  and the families' observers), vectorised numpy;
- ``"numba"``: the same step as a few compiled loops over worlds and UAVs
  (:mod:`sim_server.kernels.flight`, :mod:`~sim_server.kernels.sense`,
  :mod:`~sim_server.kernels.observe`, glued by :mod:`~sim_server.kernels.step`), bit for bit
  the reference's results (``tests/test_compiled_engine.py``).

``None`` (the default) means numba when it can be imported and the scenario is one the kernels
cover (:func:`unsupported`), else numpy. This module imports no numba, so the choice costs
nothing where it is not installed.
"""

from __future__ import annotations

import importlib.util
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from sim_server.config import Scenario

KERNELS = ("numba", "numpy")
"""Kernel names, as ``--kernel`` takes them."""

COMPILED_FAMILIES = ("wargame", "wargame_po")
"""Scenario families whose observation and reward the compiled kernels build."""


class KernelUnavailableError(ValueError):
    """The kernel asked for cannot run here (numba missing) or on this scenario."""


def numba_available() -> bool:
    """Whether numba can be imported."""
    return importlib.util.find_spec("numba") is not None


def unsupported(scenario: Scenario) -> str | None:
    """Why the compiled kernels cannot step ``scenario``, or None when they can."""
    if scenario.family.name not in COMPILED_FAMILIES:
        return (f"family {scenario.family.name!r} has no compiled observation "
                f"(compiled: {', '.join(COMPILED_FAMILIES)})")
    if scenario.reward.proximity_penalty:  # route_distance is: numpy's fields, passed in
        return "[reward] proximity_penalty has no compiled reward term"
    return None


def resolve_kernel(kernel: str | None, scenario: Scenario) -> str:
    """The kernel to use for ``kernel`` (a name of :data:`KERNELS`, or None: the best here).

    Raises :class:`KernelUnavailableError` when ``"numba"`` is asked for and numba is not
    installed or cannot step the scenario, and ``ValueError`` for an unknown name.
    """
    if kernel is None:
        return "numba" if numba_available() and unsupported(scenario) is None else "numpy"
    if kernel not in KERNELS:
        raise ValueError(f"unknown kernel {kernel!r}; known: {', '.join(KERNELS)}")
    if kernel == "numba":
        if not numba_available():
            raise KernelUnavailableError(
                "kernel 'numba' asked for but numba is not installed (pip install numba, "
                "see constraints.txt), or use kernel 'numpy'")
        if (why := unsupported(scenario)) is not None:
            raise KernelUnavailableError(f"kernel 'numba' cannot step this scenario: {why}")
    return kernel
