"""The files of one recording: ``NAME.rrd`` and its later parts ``NAME.2.rrd``, ``NAME.3.rrd``...

``acs-viz`` cuts a long recording into parts (each a complete file with its footer, all
under one recording id); ``acs-replay`` opens, verifies and summarises them together.
"""

from __future__ import annotations

from pathlib import Path


def part_path(save: Path, part: int) -> Path:
    """Where part ``part`` (from 1) of the recording ``save`` goes: ``save`` itself for the
    first, ``NAME.<part>.rrd`` beside it for the others."""
    if part < 1:
        raise ValueError(f"parts are numbered from 1, not {part}")
    return save if part == 1 else save.with_name(f"{save.stem}.{part}{save.suffix}")


def recording_parts(path: Path) -> list[Path]:
    """``path`` and the later parts that exist beside it, in order (up to the first gap)."""
    parts = [path]
    while (later := part_path(path, len(parts) + 1)).is_file():
        parts.append(later)
    return parts
