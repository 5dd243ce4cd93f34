"""Every command of the project, and the reference page of their flags and exit statuses.

:data:`COMMANDS` maps each console script to its module (the same table as
``[project.scripts]`` in ``pyproject.toml``, which a test keeps equal). Each module has a
``build_parser()`` and ``EXIT_CODES``, what each exit status
means. ``python -m apps.commands`` writes the sections of ``docs/commands.md`` from them
(below :data:`MARKER`; the introduction above it is written by hand), so the page cannot
drift from the code (a test compares the two).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path

from launch.atomic import write_bytes_atomic
from launch.cli import plain, shows_default

COMMANDS = {
    "acs-server": "apps.server",
    "acs-agent": "apps.agent",
    "acs-evaluator": "apps.evaluator",
    "acs-trainer": "apps.trainer",
    "acs-viz": "apps.viz",
    "acs-replay": "apps.replay",
    "acs-dis": "apps.dis",
    "acs-demo": "apps.demo",
    "acs-eval": "apps.eval",
    "acs-train": "apps.train",
    "acs-results": "apps.results",
    "acs-bench": "apps.bench",
    "acs-up": "apps.up",
    "acs-router": "apps.router",
    "acs-secure": "apps.secure",
}
"""Console script -> the module whose ``main`` it runs."""

PAGE = Path(__file__).resolve().parent.parent / "docs" / "commands.md"
"""Where the reference page goes."""

MARKER = "<!-- generated below by python -m apps.commands: edit the parsers, not this -->"
"""Everything after this line of the page is generated; everything before it is written by
hand (the introduction and the table of shared flags)."""


def parser_of(module_name: str) -> argparse.ArgumentParser:
    """The parser of a command module (its ``build_parser``)."""
    return importlib.import_module(module_name).build_parser()


def _flag_rows(parser: argparse.ArgumentParser) -> list[str]:
    rows = []
    for action in parser._actions:
        if action.help == argparse.SUPPRESS or isinstance(action, argparse._HelpAction):
            continue
        if isinstance(action, argparse._SubParsersAction):
            rows.append(f"| `{{{','.join(action.choices)}}}` | | subcommands (see "
                        f"`{parser.prog} SUBCOMMAND --help`) |")
            continue
        names = ", ".join(f"`{n}`" for n in action.option_strings) or f"`{action.dest}`"
        if action.metavar and action.option_strings:
            names += f" `{action.metavar}`"
        elif action.choices and not isinstance(action, argparse.BooleanOptionalAction):
            names += " `{" + ",".join(str(c) for c in action.choices) + "}`"
        default = action.default
        shown = f"`{default}`" if shows_default(default) else ""
        text = plain(action.help or "").replace("|", "\\|").replace("\n", " ")
        rows.append(f"| {names} | {shown} | {text} |")
    return rows


def section(command: str, module_name: str) -> list[str]:
    """The page's section of one command: what it does, its flags, its exit statuses."""
    module = importlib.import_module(module_name)
    parser = parser_of(module_name)
    summary = plain((module.__doc__ or "").strip().splitlines()[0]).split(": ", 1)[-1]
    lines = [f"## {command}", "", summary, "", "| flag | default | what |", "|---|---|---|",
             *_flag_rows(parser), "", "| exit status | when |", "|---:|---|"]
    lines += [f"| {code} | {what} |" for code, what in sorted(module.EXIT_CODES.items())]
    return [*lines, ""]


def render(page: Path = PAGE) -> str:
    """The whole reference page: its hand-written part, then every command's section."""
    intro = page.read_text().split(MARKER)[0] if page.exists() else "# Commands\n\n"
    lines = [intro.rstrip("\n") + "\n", MARKER, ""]
    for command, module_name in COMMANDS.items():
        lines += section(command, module_name)
    return "\n".join(lines).rstrip("\n") + "\n"


def main(argv: list[str] | None = None) -> int:
    """Write ``docs/commands.md`` (or ``--check`` it); the exit status."""
    p = argparse.ArgumentParser(prog="python -m apps.commands", description=__doc__)
    p.add_argument("--check", action="store_true",
                   help="exit 1 if docs/commands.md differs from the code instead of writing")
    args = p.parse_args(argv)
    text = render()
    if args.check:
        same = PAGE.exists() and PAGE.read_text() == text
        print(f"{PAGE}: {'up to date' if same else 'out of date'}")
        return 0 if same else 1
    write_bytes_atomic(PAGE, text.encode())
    print(f"wrote {PAGE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
