"""Msgpack payloads and decoded values as text for a document: annotated hex dumps, arrays
as ``<dtype [shape]> values``, and JSON wrapped to a width.

Hex dumps are cut at the byte boundaries msgpack itself reports (``Unpacker.tell``), so an
annotated line holds exactly the bytes of one map entry.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import msgpack
import numpy as np

from study.doc_client import WIRE_DTYPES

WIDTH = 100
"""Widest line the text aims for."""
NOTE_COLUMN = 52
"""Widest hex part before an annotation moves to a line of its own."""


def hex_of(data: bytes) -> str:
    """Bytes as space-separated hex pairs."""
    return data.hex(" ")


def hex_lines(data: bytes, per_line: int = 30) -> list[str]:
    """A flat hex dump, ``per_line`` bytes a line."""
    return [hex_of(data[i:i + per_line]) for i in range(0, len(data), per_line)]


def number(x: Any, digits: int = 6) -> str:
    """A number rounded to ``digits`` decimals, without trailing zeros (``1000``, ``0.6``)."""
    if isinstance(x, bool | np.bool_):
        return str(bool(x))
    if isinstance(x, int | np.integer):
        return str(int(x))
    text = f"{float(x):.{digits}f}".rstrip("0").rstrip(".")
    return "0" if text == "-0" else text


def values(array: Any) -> str:
    """Nested-list text of an array's values, each rounded by :func:`number`."""
    if np.ndim(array) == 0:
        return number(array[()] if isinstance(array, np.ndarray) else array)
    return "[" + ", ".join(values(item) for item in array) + "]"


def array(a: np.ndarray) -> str:
    """``<dtype [shape]> values`` (the dtype by its wire name)."""
    return f"<{wire_dtype(a)} {list(a.shape)}> {values(a)}"


def wire_dtype(a: np.ndarray) -> str:
    """The wire name of an array's dtype (section 3.2)."""
    return "bool" if a.dtype == np.bool_ else a.dtype.name


def wrap(text: str, indent: int, width: int = WIDTH, after: str = "],") -> list[str]:
    """``text`` cut after an ``after`` (dropping the space behind it) wherever a line would
    pass ``width``; every line but the first is indented to column ``indent``."""
    parts = text.split(after + " ")
    lines = [parts[0]]
    for part in parts[1:]:
        start = indent if len(lines) > 1 else 0
        if start + len(lines[-1]) + len(after) + 1 + len(part) <= width:
            lines[-1] += after + " " + part
        else:
            lines[-1] += after
            lines.append(part)
    return [lines[0], *(" " * indent + line for line in lines[1:])]


def wrapped_json(value: Any, width: int = WIDTH, start: int = 0, indent: int = 1
                 ) -> list[str]:
    """``value`` as JSON whose first line begins at column ``start``: items are packed onto
    lines of at most ``width``, continued at column ``indent``; a container that does not fit
    opens where it stands, its items continued two columns in from its line's."""
    text = json.dumps(value)
    if start + len(text) <= width or not isinstance(value, dict | list) or not value:
        return [text]
    items = ([(json.dumps(k) + ": ", v) for k, v in value.items()] if isinstance(value, dict)
             else [("", v) for v in value])
    opening, closing = ("{", "}") if isinstance(value, dict) else ("[", "]")
    lines: list[str] = []
    line = opening

    def column() -> int:
        return (0 if lines else start) + len(line)

    for n, (prefix, item) in enumerate(items):
        piece = prefix + json.dumps(item)
        sep = ", " if n else ""
        if column() + len(sep) + len(piece) + 1 <= width:
            line += sep + piece
            continue
        if n:
            lines.append(line + ",")
            line = " " * indent
        if column() + len(piece) + 1 <= width or not isinstance(item, dict | list):
            line += piece
            continue
        sub = wrapped_json(item, width, column() + len(prefix), indent + 2)
        line += prefix + sub[0]
        for extra in sub[1:]:
            lines.append(line)
            line = extra
    return [*lines, line + closing]


@dataclass(frozen=True)
class Entry:
    """One map entry of a payload: its key and value, decoded and as bytes."""

    key: str
    value: Any
    key_bytes: bytes
    value_bytes: bytes


def map_entries(payload: bytes) -> tuple[bytes, list[Entry]]:
    """The header bytes of a payload's top-level map and its entries, in wire order."""
    unpacker = msgpack.Unpacker(raw=False)
    unpacker.feed(payload)
    size = unpacker.read_map_header()
    entries, start = [], unpacker.tell()
    header = payload[:start]
    for _ in range(size):
        key = unpacker.unpack()
        middle = unpacker.tell()
        value = unpacker.unpack()
        end = unpacker.tell()
        entries.append(Entry(key, value, payload[start:middle], payload[middle:end]))
        start = end
    return header, entries


def map_header_note(header: bytes, size: int) -> str:
    """How a map header reads: ``map of 3`` or ``map16 of 19 entries``."""
    return f"map of {size}" if len(header) == 1 else f"map{8 * (len(header) - 1)} of {size} entries"


Note = Callable[[Entry], str]
"""Annotation of one entry (``"key": value`` and any remark)."""


def annotated(payload: bytes, note: Note, keys: Sequence[str] | None = None,
              indent: str = "") -> list[str]:
    """An annotated hex dump of a map payload, one entry a line (typed arrays entry by
    entry); only the entries in ``keys`` when given, a ``...`` line for each run left out."""
    header, entries = map_entries(payload)
    rows: list[tuple[str, str]] = [(indent + hex_of(header), map_header_note(header,
                                                                            len(entries)))]
    skipped = 0
    for entry in entries:
        if keys is not None and entry.key not in keys:
            skipped += 1
            continue
        if skipped:
            rows.append((indent + "...", f"{skipped} more entries"))
            skipped = 0
        if is_blob(entry.value):
            rows.append((indent + f"{hex_of(entry.key_bytes)}  {hex_of(entry.value_bytes[:1])}",
                         f"{json.dumps(entry.key)}: map of 3 (a typed array)"))
            rows += blob_rows(entry.value_bytes, indent + "  ")
        else:
            rows.append((indent + f"{hex_of(entry.key_bytes)}  {hex_of(entry.value_bytes)}",
                         note(entry)))
    if skipped:
        rows.append((indent + "...", f"{skipped} more entries"))
    return aligned(rows)


def is_blob(value: Any) -> bool:
    """Whether a decoded value is a typed array's map (section 3.2)."""
    return isinstance(value, dict) and set(value) == {"dtype", "shape", "data"}


BLOB_BYTES_SHOWN = 12
"""A typed array's data is shown whole up to this many bytes, else its first 8 and ``...``."""


def blob_rows(payload: bytes, indent: str) -> list[tuple[str, str]]:
    """The three entries of a typed array's map, the data decoded in the annotation."""
    _, entries = map_entries(payload)
    blob = {e.key: e.value for e in entries}
    decoded = np.frombuffer(blob["data"], dtype=WIRE_DTYPES[blob["dtype"]])
    rows = []
    for e in entries:
        if e.key != "data":
            rows.append((indent + f"{hex_of(e.key_bytes)}  {hex_of(e.value_bytes)}",
                         f"{json.dumps(e.key)}: {json.dumps(e.value)}"))
            continue
        head = len(e.value_bytes) - len(e.value)
        shown = e.value if len(e.value) <= BLOB_BYTES_SHOWN else e.value[:8]
        more = "" if shown is e.value else " ..."
        listed = ", ".join(number(x) for x in decoded[:9 if not more else 2])
        rows.append((indent + f"{hex_of(e.key_bytes)}  {hex_of(e.value_bytes[:head])}  "
                     f"{hex_of(shown)}{more}",
                     f'"data": bin{8 * (head - 1)}({len(e.value)}): {listed}'
                     + (", ..." if more else "")))
    return rows


def aligned(rows: Sequence[tuple[str, str]]) -> list[str]:
    """Hex parts and annotations in two columns; a hex part too wide for the column has its
    annotation on the next line."""
    column = max((len(h) for h, _ in rows if len(h) <= NOTE_COLUMN), default=0) + 3
    lines = []
    for hex_part, note in rows:
        if len(hex_part) < column:
            lines.append(f"{hex_part:<{column}}{note}".rstrip())
        else:
            lines += [hex_part, " " * column + note]
    return lines
