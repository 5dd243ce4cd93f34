"""Where numba keeps the compiled kernels between processes, so a server starts fast.

Numba caches a ``@njit(cache=True)`` function next to its source (``__pycache__``), or in
``NUMBA_CACHE_DIR`` when that is set. An installed package may sit in a folder nobody can write
(a container image): then numba would refuse to cache at all. :func:`numba_with_cache` keeps a
set ``NUMBA_CACHE_DIR`` and a writable source folder as they are, and otherwise points numba's
cache at the first writable one of ``$XDG_CACHE_HOME/acs-gateway/numba`` (default
``~/.cache``) and ``<tempdir>/acs-gateway-numba-<uid>``.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

SOURCE_DIR = Path(__file__).resolve().parent
"""The kernels' folder: numba's own choice of cache place (its ``__pycache__``)."""


def _writable(folder: Path) -> bool:
    """Whether a file can be created in ``folder`` (made if missing)."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            return True
    except OSError:
        return False


def fallback_dirs() -> list[Path]:
    """Cache folders to try, in order, when the source folder is not writable."""
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    uid = os.getuid() if hasattr(os, "getuid") else "user"
    return [base / "acs-gateway" / "numba",
            Path(tempfile.gettempdir()) / f"acs-gateway-numba-{uid}"]


def cache_dir() -> Path | None:
    """The folder numba should cache in, or None for its default (next to the source)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return Path(os.environ["NUMBA_CACHE_DIR"])
    if _writable(SOURCE_DIR / "__pycache__"):
        return None
    return next((d for d in fallback_dirs() if _writable(d)), None)


def numba_with_cache() -> ModuleType:
    """Import numba with its cache folder set (see the module docstring); return the module."""
    import numba

    folder = cache_dir()
    if folder is not None and not numba.config.CACHE_DIR:
        numba.config.CACHE_DIR = str(folder)
    return numba


def where() -> str:
    """The cache folder numba uses for the kernels, for logs."""
    import numba

    return numba.config.CACHE_DIR or str(SOURCE_DIR / "__pycache__")


def kernel(**options: Any) -> Callable[[Callable[..., Any]], Any]:
    """``numba.njit`` with the kernels' options: cached on disk, releasing the GIL, and numpy's
    error model (a float division by zero gives inf/NaN instead of raising, which lets loops
    of divisions be vectorised; no kernel divides by zero). ``options`` add to them.

    Where numba cannot be imported the function is left as it is: it then runs as plain
    Python (the same results, slowly), which only the numpy kernel does there.
    """
    try:
        numba = numba_with_cache()
    except ImportError:
        return _plain
    return numba.njit(cache=True, nogil=True, error_model="numpy", **options)


def _plain(function: Callable[..., Any]) -> Callable[..., Any]:
    """The identity decorator, :func:`kernel` without numba."""
    return function
