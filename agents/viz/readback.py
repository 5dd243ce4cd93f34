"""Read a recording back into plain values per entity, component and tick.

Used by the tests (to check a recording against the frames the server sent) and by
``acs-replay --summary``. Built on :class:`rerun.chunk.RrdReader`, whose stream reads files
with or without an RRD footer (``acs-viz --no-footer`` writes none; Rerun's warning that a
file has none is not repeated here). A file that is not a recording raises
:class:`NotARecordingError`.
"""

from __future__ import annotations

import warnings
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rerun.chunk import RrdReader

TIMELINE = "tick"
"""The timeline rows are keyed by."""
ROW_ID = "rerun.controls.RowId"
"""Column of row ids (not a component)."""
NO_FOOTER_WARNING = "RRD file has no footer"
"""Start of the warning :class:`~rerun.chunk.RrdReader` gives for a file without a footer."""


@dataclass
class EntityData:
    """What one entity holds: static components, and per-tick rows of temporal ones."""

    static: dict[str, Any] = field(default_factory=dict)
    """Component name (e.g. ``Points3D:radii``) -> value logged with ``static=True``."""
    rows: dict[str, list[tuple[int, Any]]] = field(default_factory=lambda: defaultdict(list))
    """Component name -> (tick, value) rows in logging order."""

    def at(self, component: str) -> dict[int, Any]:
        """Tick -> value of ``component``; of several rows at one tick the last wins."""
        return dict(self.rows.get(component, []))


@dataclass
class Recording:
    """A recording file, read back."""

    entities: dict[str, EntityData]
    """Entity path (with its leading ``/``) -> its data."""
    n_recordings: int
    """Recording stores in the file."""
    n_blueprints: int
    """Blueprint stores in the file (the embedded default blueprint)."""


class NotARecordingError(ValueError):
    """A file Rerun cannot read as a recording (its reason in the message)."""


def read_recording(path: str | Path) -> Recording:
    """Read every chunk of the first recording store in ``path``."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=NO_FOOTER_WARNING)
        try:
            reader = RrdReader(path)
        except RuntimeError as exc:   # what rerun raises for a file it cannot read
            raise NotARecordingError(str(exc)) from None
    entities: dict[str, EntityData] = defaultdict(EntityData)
    for chunk in reader.stream().to_chunks():
        table = chunk.to_record_batch()
        entity = entities[chunk.entity_path]
        skip = {ROW_ID, *chunk.timeline_names}
        components = [k for k in table.schema.names if k not in skip]
        data = {k: table.column(k).to_pylist() for k in components}
        if TIMELINE in chunk.timeline_names:
            data[TIMELINE] = table.column(TIMELINE).to_pylist()
        if chunk.is_static:
            for name in components:
                entity.static[name] = data[name][-1]
            continue
        if TIMELINE not in data:
            continue
        for name in components:
            entity.rows[name].extend((tick, value) for tick, value
                                     in zip(data[TIMELINE], data[name], strict=True)
                                     if value is not None)
    return Recording(entities=dict(entities), n_recordings=len(reader.recordings()),
                     n_blueprints=len(reader.blueprints()))


def summary(recording: Recording) -> str:
    """One line per entity: temporal rows, tick range, components."""
    lines = [f"{recording.n_recordings} recording(s), {recording.n_blueprints} blueprint(s)"]
    for path in sorted(recording.entities):
        entity = recording.entities[path]
        ticks = [t for rows in entity.rows.values() for t, _ in rows]
        span = f"ticks {min(ticks)}..{max(ticks)}" if ticks else "static"
        names = sorted({*entity.static, *entity.rows})
        lines.append(f"{path}: {len(set(ticks))} ticks, {span}; {', '.join(names)}")
    return "\n".join(lines)
