"""The worked example of docs/protocol.md (section 10), written from real servers.

    python -m study.protocol_example            # capture and rewrite the section
    python -m study.protocol_example --check    # exit 1 with a diff when the document differs

The sessions are those of :mod:`study.protocol_capture`, the text that of
:mod:`study.protocol_steps` and :mod:`study.protocol_refusals`; it goes between the two marker
lines :data:`BEGIN` and :data:`END` of the document.
"""

from __future__ import annotations

import argparse
import difflib
import re
import sys
import textwrap
from pathlib import Path

from study.protocol_capture import Capture, capture
from study.protocol_refusals import refusals_to_cap
from study.protocol_steps import step_connect_to_frame1

DOC = Path(__file__).resolve().parent.parent / "docs" / "protocol.md"
"""The document the section is part of."""
BEGIN = ("<!-- generated below by python -m study.protocol_example from real servers: edit the "
         "generator, not this -->")
"""The line before the generated text."""
END = "<!-- end of the generated example -->"
"""The line after it."""


PROSE_WIDTH = 94
"""Width the section's prose is filled to, as the rest of the document."""


def fill(prose: str) -> str:
    """``prose`` filled to :data:`PROSE_WIDTH`, never breaking inside a code span."""
    kept = re.sub(r"`[^`]*`", lambda m: m.group().replace(" ", "\0"), prose)
    return textwrap.fill(kept, PROSE_WIDTH, break_long_words=False,
                         break_on_hyphens=False).replace("\0", " ")


def render(cap: Capture) -> str:
    """The generated text of the section (without the markers): fenced blocks as they are,
    prose filled."""
    chunks = [*step_connect_to_frame1(cap), *refusals_to_cap(cap)]
    return "\n\n".join(chunk if chunk.startswith("```") else fill(chunk)
                       for chunk in chunks) + "\n"


def with_section(document: str, section: str) -> str:
    """``document`` with the text between its markers replaced by ``section``."""
    head, begin, rest = document.partition(BEGIN + "\n")
    _, end, tail = rest.partition(END + "\n")
    if not begin or not end:
        raise ValueError(f"the document lacks the marker lines {BEGIN!r} and {END!r}")
    return f"{head}{BEGIN}\n\n{section}\n{END}\n{tail}"


def differences(document: str, expected: str) -> str:
    """A unified diff from the document as it is to the document as generated."""
    return "".join(difflib.unified_diff(document.splitlines(keepends=True),
                                        expected.splitlines(keepends=True),
                                        "docs/protocol.md", "generated"))


def main(argv: list[str] | None = None) -> int:
    """Capture, then rewrite the section or (``--check``) compare it."""
    parser = argparse.ArgumentParser(prog="python -m study.protocol_example",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true",
                        help="exit 1 with a diff when the document differs, write nothing")
    args = parser.parse_args(argv)
    document = DOC.read_text()
    expected = with_section(document, render(capture()))
    if args.check:
        diff = differences(document, expected)
        sys.stdout.write(diff)
        return 1 if diff else 0
    DOC.write_text(expected)
    return 0


if __name__ == "__main__":
    sys.exit(main())
