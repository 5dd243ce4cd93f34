"""The package layout's import rules hold: every import of project code points the allowed way.

The rooms, innermost first: ``acs_bridge`` (the contract) imports nothing of ours; ``launch``
(child processes, atomic files, the shared command-line flags) only ``acs_bridge``;
``sim_server`` (the engine) and ``agents`` (learning, acting, measuring at run time) never
each other; ``bench`` (benchmark scripts) and ``study`` (the research: reproduction,
ablations, results page) sit above those and never import each other or ``apps``
(``study.doc_client``, the client written from docs/protocol.md alone, imports nothing of
ours); ``apps`` (every command) may import anything. Besides imports, no module outside
``bench`` and ``apps.bench`` starts a bench script as a child process (``python -m
bench.X``), since such a call is an import the rules above could not see.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

PACKAGES = ("acs_bridge", "launch", "sim_server", "agents", "bench", "study", "apps")
"""Every top-level package of the project."""

FORBIDDEN = {
    "acs_bridge": ("sim_server", "agents", "launch", "bench", "study", "apps"),
    "launch": ("sim_server", "agents", "bench", "study", "apps"),
    "sim_server": ("agents", "launch", "bench", "study", "apps"),
    "agents": ("sim_server", "bench", "study", "apps"),
    "agents.learn": ("agents.viz", "agents.dis"),
    "agents.pilots": ("agents.viz", "agents.dis", "agents.evaluation"),
    "agents.evaluation": ("agents.viz", "agents.dis", "agents.pilots"),
    "agents.viz": ("agents.learn", "agents.pilots"),
    "bench": ("study", "apps"),
    "study": ("bench", "apps"),
    "study.doc_client": PACKAGES,
}
"""Package -> packages its modules must not import (the most specific package's rule and every
enclosing package's rule apply)."""

SUBPROCESS_BENCH_ALLOWED = ("bench", "apps.bench")
"""Modules (and their submodules) that may start ``bench.*`` modules as child processes."""


def imported_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def bench_modules_named(path: Path) -> set[str]:
    """String constants that name a ``bench.*`` module (what a ``python -m`` call would run)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    return {node.value for node in ast.walk(tree)
            if isinstance(node, ast.Constant) and isinstance(node.value, str)
            and (node.value.startswith("bench.") or node.value.startswith("-m bench."))
            and " " not in node.value.removeprefix("-m ")}


def module_name(path: Path) -> str:
    return ".".join(path.relative_to(ROOT).with_suffix("").parts)


def within(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


def rules_for(module: str) -> tuple[str, ...]:
    return tuple(bad for package, banned in FORBIDDEN.items()
                 if within(module, package) for bad in banned)


SOURCES = sorted(p for package in PACKAGES for p in (ROOT / package).rglob("*.py"))


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(ROOT)))
def test_imports_point_the_allowed_way(path: Path) -> None:
    banned = rules_for(module_name(path))
    wrong = sorted(name for name in imported_modules(path)
                   if any(within(name, b) for b in banned))
    assert not wrong, f"{module_name(path)} must not import {wrong}"


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_bench_script_is_started_from_outside_bench(path: Path) -> None:
    if any(within(module_name(path), allowed) for allowed in SUBPROCESS_BENCH_ALLOWED):
        return
    named = bench_modules_named(path)
    assert not named, f"{module_name(path)} starts bench scripts {sorted(named)}"


def test_every_top_level_package_has_rules() -> None:
    found = {p.parent.name for p in ROOT.glob("*/__init__.py")} - {"tests"}
    assert found == set(PACKAGES), f"packages without layering rules: {found - set(PACKAGES)}"


def test_the_rules_catch_a_wrong_import(tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text("from apps.agent import main\nimport sim_server.engine\n"
                   "CMD = ['python', '-m', 'bench.soak']\n")
    assert imported_modules(bad) == {"apps.agent", "sim_server.engine"}
    assert bench_modules_named(bad) == {"bench.soak"}
    assert "apps" in rules_for("agents.learn.replay")
    assert "sim_server" in rules_for("acs_bridge.client")
    assert "bench" in rules_for("study.reproduce")
    assert rules_for("apps.demo") == ()
