"""Compiled (numba) kernels of the built-in engine's step, and the choice between them.

``AcsEngine(..., kernel=...)`` and ``acs-server --kernel`` pick how a step is computed:

- ``"numpy"``: the reference implementation of flight, layouts and sensing
  (``sim_server.dynamics``, ``layout``, ``sensors``, ``rewards``), vectorised numpy;
- ``"numba"``: the same step as a few compiled loops over worlds and UAVs
  (:mod:`sim_server.kernels.flight`, :mod:`~sim_server.kernels.layout`,
  :mod:`~sim_server.kernels.sense`, glued by :mod:`~sim_server.kernels.step`), bit for bit
  the reference's results (``tests/test_compiled_engine.py``).

Either way the observation and the reward are the family's own compiled functions, written
once (``sim_server.families.contract``; :mod:`~sim_server.kernels.family`): every family and
every ``[reward]`` term runs on both kernels, so no scenario is ever left to numpy. ``None``
(the default) therefore means numba wherever it can be imported, and numpy only where it
cannot (``acs-server`` says so in its start-up log: ``kernel numpy (numba is not
installed)``). This module imports no numba, so the choice costs nothing there.
"""

from __future__ import annotations

import importlib.util
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from sim_server.config import Scenario

KERNELS = ("numba", "numpy")
"""Kernel names, as ``--kernel`` takes them."""


class KernelUnavailableError(ValueError):
    """The kernel asked for cannot run here (numba missing)."""


def numba_available() -> bool:
    """Whether numba can be imported."""
    return importlib.util.find_spec("numba") is not None


def resolve_kernel(kernel: str | None, scenario: Scenario) -> str:
    """The kernel to use for ``kernel`` (a name of :data:`KERNELS`, or None: numba where it
    is installed) on ``scenario`` (every scenario runs on both).

    Raises :class:`KernelUnavailableError` when ``"numba"`` is asked for and numba is not
    installed, and ``ValueError`` for an unknown name.
    """
    if kernel is None:
        return "numba" if numba_available() else "numpy"
    if kernel not in KERNELS:
        raise ValueError(f"unknown kernel {kernel!r}; known: {', '.join(KERNELS)}")
    if kernel == "numba" and not numba_available():
        raise KernelUnavailableError(
            "kernel 'numba' asked for but numba is not installed (pip install numba, "
            "see constraints.txt), or use kernel 'numpy'")
    return kernel
