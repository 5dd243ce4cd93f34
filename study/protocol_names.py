"""The names docs/protocol.md documents, by kind, and its changelog (section 11).

:func:`documented_names` reads them from the document's own structure: message kinds (the
``kind`` row of section 3.1), message fields (the first column of section 4's tables and the
keys of the maps their cells spell out, ``{lat: ..., lon: ...}``), ``info`` keys (those of
section 4.1), event kinds and their fields (section 4.6), key expressions (section 2's table),
queryables (section 8's table), selector parameters (named after "selector parameters") and
error codes (section 9's table).

The same function made ``docs/protocol-v1-names.json`` from the last version-1 document
(``python -m study.protocol_names --commit COMMIT``), so a test can require every name added
or removed since version 1 to be named in the changelog.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent.parent / "docs"
"""The documents folder."""
DOC = DOCS / "protocol.md"
"""The protocol document."""
V1_NAMES = DOCS / "protocol-v1-names.json"
"""The names the last version-1 document documented, and the commit it was read from."""

_CODE = re.compile(r"`([^`]+)`")
_MAP_KEY = re.compile(r"[{,]\s*([a-z_][a-z0-9_]*)(?=\s*[:,}])")
_SELECTOR = re.compile(r"selector parameters?((?:,?\s*(?:and\s+)?`[^`]+`)+)")
_EVENT_FIELD = re.compile(r"`([a-z_]+)`:")


def sections(text: str, level: str = "##") -> dict[str, str]:
    """The document's numbered sections (``## 4.`` or ``### 4.6``), by number."""
    parts = re.split(rf"^{level} (\d+(?:\.\d+)?)\.? ", text, flags=re.MULTILINE)
    return dict(zip(parts[1::2], parts[2::2], strict=True))


def tables(text: str) -> list[tuple[str, list[list[str]]]]:
    """Every markdown table in ``text``: its header's first cell and its body rows, as cells."""
    found: list[tuple[str, list[list[str]]]] = []
    table: list[list[str]] = []
    for line in [*text.splitlines(), ""]:
        if line.startswith("|"):
            table.append([cell.strip() for cell in line.strip().strip("|").split("|")])
            continue
        if len(table) > 2:
            found.append((table[0][0], table[2:]))
        table = []
    return found


def table_rows(text: str, header: str | None = None) -> list[list[str]]:
    """The body rows of the tables in ``text`` (only those whose header starts ``header``)."""
    return [row for first, rows in tables(text) if header in (None, first) for row in rows]


def first_column(text: str, header: str | None = None) -> set[str]:
    """The code spans of the tables' first column."""
    return {name for row in table_rows(text, header) for name in _CODE.findall(row[0])}


def map_keys(text: str) -> set[str]:
    """Keys of the maps spelled out in code spans of table cells, ``{a: ..., b}``."""
    return {key for row in table_rows(text) for cell in row[1:]
            for span in _CODE.findall(cell) if span.startswith("{")
            for key in _MAP_KEY.findall(span)}


def documented_names(text: str) -> dict[str, list[str]]:
    """Every name the protocol document ``text`` documents, by kind, each list sorted."""
    top = sections(text)
    messages = sections(top["4"], "###")
    events = messages.pop("4.6")
    kind_row = next(row for row in table_rows(sections(top["3"], "###")["3.1"], "field")
                    if row[0] == "`kind`")
    names = {
        "message_kinds": set(_CODE.findall(kind_row[2])),
        "message_fields": {n for part in messages.values()
                           for n in first_column(part) | map_keys(part)},
        "info_keys": first_column(messages["4.1"]) | map_keys(messages["4.1"]),
        "event_kinds": first_column(events, "`kind`"),
        "event_fields": {n for row in table_rows(events, "`kind`")
                         for n in _EVENT_FIELD.findall(row[1])},
        "key_expressions": first_column(top["2"], "key expression"),
        "queryables": first_column(top["8"], "queryable"),
        "selector_parameters": {n for match in _SELECTOR.findall(text)
                                for n in _CODE.findall(match)},
        "error_codes": first_column(top["9"], "`code`"),
    }
    return {kind: sorted(found) for kind, found in names.items()}


def changelog(text: str) -> str:
    """Section 11's two lists of changes: from version 1, and within version 2."""
    versioning = sections(text)["11"]
    start = versioning.index("- **Version 2** (from version 1)")
    return versioning[start:].split("\n\n")[0]


def v1_names() -> dict[str, list[str]]:
    """The names of the last version-1 document (:data:`V1_NAMES`)."""
    return json.loads(V1_NAMES.read_text())["names"]


def main(argv: list[str] | None = None) -> int:
    """Write :data:`V1_NAMES` from the protocol document of a commit."""
    parser = argparse.ArgumentParser(prog="python -m study.protocol_names",
                                     description=main.__doc__)
    parser.add_argument("--commit", required=True,
                        help="the last commit whose docs/protocol.md describes version 1")
    args = parser.parse_args(argv)
    root = DOCS.parent
    commit = subprocess.run(["git", "rev-parse", args.commit], cwd=root, check=True,
                            capture_output=True, text=True).stdout.strip()
    text = subprocess.run(["git", "show", f"{commit}:docs/protocol.md"], cwd=root, check=True,
                          capture_output=True, text=True).stdout
    if not text.startswith("# The ACS gateway wire protocol, version 1\n"):
        parser.error(f"docs/protocol.md of {commit} is not the version-1 document")
    names = documented_names(text)
    lines = [f'  {json.dumps(kind)}: {json.dumps(found)}' for kind, found in names.items()]
    V1_NAMES.write_text(
        '{"source": "docs/protocol.md of the last commit that described protocol version 1, '
        'read by study.protocol_names.documented_names",\n'
        f' "commit": {json.dumps(commit)},\n "names": {{\n' + ",\n".join(lines) + "}}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
