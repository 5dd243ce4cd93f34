"""One compiled copy of a kernel template per scenario family, kept in numba's on-disk cache.

A template is written once for every family and calls the family's parts by the names of
:data:`~sim_server.kernels.slots.SLOTS`; :func:`specialise` makes a copy of it whose globals
bind those names to one family's ``observe``, ``reward`` and ``Constants``, and compiles it
with :func:`~sim_server.kernels.cache.kernel`. Bound as globals, the family's functions are
compiled into the copy (inlined) and cost nothing per call; passed as arguments instead they
would be typed on every call and would defeat numba's cache (a function-typed argument is
keyed by the object, new in every process).

Numba caches a function under its module and qualified name and checks only the stamp of
its own source file, so it would not see an edited family (whose code is compiled into the
copy). A copy is therefore named ``TEMPLATE__FAMILY__DIGEST``, DIGEST hashing the source of
the family's module, of every module of ``sim_server.families`` and of
``sim_server.kernels``: an edit gives another name, compiled afresh, and a stale copy is never
loaded. The cache files of the same template and family under another digest are removed
then (numba takes a file removed under it for a cache miss).
"""

from __future__ import annotations

import hashlib
import importlib
import re
import types
from collections.abc import Callable
from pathlib import Path
from typing import Any

from sim_server.families import family_module, load_family
from sim_server.kernels.cache import kernel
from sim_server.kernels.slots import SLOTS

SOURCES = (Path(__file__).resolve().parent,
           Path(importlib.import_module("sim_server.families").__file__).resolve().parent)
"""Folders whose modules every copy's digest covers: the kernels and the built-in families."""

_COPIES: dict[tuple[str, str], Any] = {}
"""(template, family module) -> its compiled copy, made once per process."""


def source_digest(module_name: str) -> str:
    """Hash of the sources a family's compiled copies are made from (see the module doc)."""
    files = sorted(path for folder in SOURCES for path in folder.glob("*.py"))
    own = Path(importlib.import_module(module_name).__file__).resolve()
    digest = hashlib.sha256()
    for path in [*files, *([] if own in files else [own])]:
        digest.update(path.name.encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()[:16]


def specialise(template: Callable[..., Any], family: str) -> Any:
    """The compiled copy of ``template`` (a plain function) for the family named ``family``."""
    name = family_module(family)
    key = (f"{template.__module__}.{template.__qualname__}", name)
    if key not in _COPIES:
        module = load_family(family)
        bound = {slot: getattr(module, part) for slot, part in SLOTS.items()}
        copy = types.FunctionType(template.__code__, {**template.__globals__, **bound},
                                  template.__name__, template.__defaults__)
        stem = f"{template.__qualname__}__{re.sub(r'[^0-9A-Za-z]', '_', name)}__"
        copy.__qualname__ = stem + source_digest(name)
        copy.__module__, copy.__doc__ = template.__module__, template.__doc__
        _COPIES[key] = kernel()(copy)
        _remove_stale(_COPIES[key], stem, copy.__qualname__)
    return _COPIES[key]


def _remove_stale(dispatcher: Any, stem: str, current: str) -> None:
    """Delete the cache files of ``stem`` copies other than ``current`` (best effort)."""
    folder = getattr(getattr(dispatcher, "_cache", None), "_cache_path", None)
    if folder is None:  # numba missing, or caching off
        return
    module = Path(dispatcher.py_func.__code__.co_filename).stem
    for path in Path(folder).glob(f"{module}.{stem}*"):
        if not path.name.startswith(f"{module}.{current}-"):
            path.unlink(missing_ok=True)


def copies() -> list[Any]:
    """Every compiled copy made in this process so far."""
    return list(_COPIES.values())


def specialised_families() -> list[str]:
    """The module of every family a copy was made for so far, in the order first asked."""
    return list(dict.fromkeys(module for _, module in _COPIES))
