"""Scenario families of the built-in engine, by name: what a UAV observes and how it is rewarded.

A scenario file names its family in ``[family] name`` (default :data:`DEFAULT_FAMILY`, the
paper's wargame). A family is one module; it opens with its card (a markdown docstring:
observation fields by name, reward) and defines what
:class:`~sim_server.families.contract.Family` lists. The engine flies, senses and keeps the
state the same way for every family, and both kernels run the family's compiled ``observe``
and ``reward``. This registry is the one place a family is known by:

- every module of this package (but ``contract``) is a built-in family, named by its module
  name (:data:`FAMILIES`): adding one is adding the module;
- a dotted name (``[family] name = "mypackage.myfamily"``) is the family in that importable
  module, wherever it lives (the test suite's own family is one).

Modules are imported only when their family is asked for, and checked for every part of
:data:`~sim_server.families.contract.PARTS`. Adding one: docs/scenarios.md, "Adding a
scenario family".
"""

from __future__ import annotations

import importlib
import pkgutil

from sim_server.families.contract import PARTS, Family

NOT_FAMILIES = frozenset({"contract"})
"""Modules of this package that are not families."""

FAMILIES: dict[str, str] = {
    info.name: f"{__name__}.{info.name}" for info in sorted(
        pkgutil.iter_modules(__path__), key=lambda info: info.name)
    if not info.name.startswith("_") and info.name not in NOT_FAMILIES}
"""Built-in family name -> module: the modules of this package."""

DEFAULT_FAMILY = "wargame"
"""The family of a scenario file without ``[family] name``."""


class UnknownFamilyError(ValueError):
    """A scenario named no family: not a built-in one, nor an importable family module."""


def family_module(name: str) -> str:
    """The module of family ``name``: a built-in name, or a dotted module name as it is."""
    if name in FAMILIES:
        return FAMILIES[name]
    if "." in name:
        return name
    raise UnknownFamilyError(f"unknown scenario family {name!r}; known: {sorted(FAMILIES)} "
                             "(or a family module by its dotted name)")


def load_family(name: str) -> Family:
    """The module of family ``name``; raises :class:`UnknownFamilyError` when there is none,
    or when the module lacks a part of the family contract (naming what is missing)."""
    module_name = family_module(name)
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise UnknownFamilyError(f"scenario family {name!r}: cannot import {module_name} "
                                 f"({exc})") from None
    missing = [part for part in PARTS if not hasattr(module, part)]
    if missing:
        raise UnknownFamilyError(f"scenario family {name!r} ({module_name}) is not a family "
                                 f"module: it lacks {', '.join(missing)} "
                                 "(sim_server.families.contract.Family)")
    return module
