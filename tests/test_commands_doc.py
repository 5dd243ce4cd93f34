"""docs/commands.md is what the commands' parsers say, and every console script is in apps/."""

from __future__ import annotations

import importlib
import tomllib
from pathlib import Path

import pytest

from apps import commands

ROOT = Path(__file__).resolve().parent.parent


def test_every_console_script_is_a_command_module_of_apps() -> None:
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    assert {name: target.split(":")[0] for name, target in scripts.items()} == commands.COMMANDS
    assert all(target.endswith(":main") and target.startswith("apps.")
               for target in scripts.values())


@pytest.mark.parametrize("module_name", sorted(commands.COMMANDS.values()))
def test_every_command_documents_its_exit_statuses(module_name: str) -> None:
    module = importlib.import_module(module_name)
    assert 0 in module.EXIT_CODES and all(module.EXIT_CODES.values())
    assert 2 in module.EXIT_CODES, "bad flags exit 2 (argparse), and the page must say so"


def test_the_reference_page_is_what_the_parsers_say(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("ACS_SIM", raising=False)   # --sim's default comes from it
    assert commands.PAGE.read_text() == commands.render(), (
        "docs/commands.md is stale: run python -m apps.commands")


def test_help_shows_each_default_once_and_no_markup(capsys: pytest.CaptureFixture) -> None:
    for module_name in commands.COMMANDS.values():
        text = commands.parser_of(module_name).format_help()
        assert "(default: None)" not in text and "``" not in text and ":func:" not in text
        assert text.count("(default:") == len(
            [line for line in text.splitlines() if "(default:" in line]), module_name
