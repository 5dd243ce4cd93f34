"""Reading a frame of known array shapes without building its arrays.

A :class:`FrameLayout` holds the exact bytes of every key and typed-blob header of a frame of
one ``info`` (as :meth:`~acs_bridge.messages.Frame.to_bytes` writes it); its
:meth:`FrameLayout.read` checks them all with one match and hands back a frame whose
:class:`LazyStepResult` builds each array on first read. :func:`acs_bridge.validate.read_frame`
uses it and falls back to the eager decoder for anything else.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from typing import Any

import numpy as np

from acs_bridge.engine import StepResult
from acs_bridge.messages import Frame
from acs_bridge.schema import (
    PROTOCOL_VERSION,
    blob_header,
    map_header,
    packed,
    unpack_exact,
    unpack_values,
)

WIRE_ORDER = (
    "obs", "reward", "terminated", "truncated", "episode", "episode_step", "reset",
    "uav.enu", "uav.lla", "uav.ecef", "uav.vel_enu", "uav.status",
    "radar.enu", "radar.lla", "radar.ecef", "radar.range_m",
    "target.enu", "target.lla", "target.ecef", "target.found")
"""A frame's arrays (dotted names) in the order the built-in engines' frames carry them:
:meth:`Frame.to_bytes` writes the state's fields in this order, each entity map in the
order its engine built it."""

ArraySpec = tuple[np.dtype, tuple[int, ...]]
"""An array's dtype and shape."""

_Placed = tuple[str | None, np.dtype, tuple[int, ...], int, int]
"""Where one array lies in a payload: its key in its entity map (None: a field of its own),
dtype, shape, and the start and stop of its data, relative to the layout's start."""

_HEAD_KEYS = ["run", "seq", "tick", "time_s"]
"""The keys that follow ``sim`` in a frame, in :meth:`Frame.to_bytes` order."""

_HEAD_BYTES = 1024
"""Most bytes the fields ``sim`` to ``time_s`` may take for :class:`FrameLayout` to read
the frame (longer ones are decoded eagerly)."""


def _array(payload: bytes, base: int, placed: _Placed) -> np.ndarray:
    """The read-only array at ``placed`` (offsets from ``base``), on a copy of its bytes,
    as the eager decoder builds it."""
    _, dtype, shape, start, stop = placed
    return np.ndarray(shape, dtype, payload[base + start:base + stop])


def _build(payload: bytes, base: int, blobs: tuple[_Placed, ...]) -> Any:
    """One state field: an array, or an entity map of arrays."""
    if blobs[0][0] is None:
        return _array(payload, base, blobs[0])
    return {placed[0]: _array(payload, base, placed) for placed in blobs}


class _BuiltOnRead:
    """A field of :class:`LazyStepResult`: built from the payload on its first read and kept
    as an instance attribute, which then hides this descriptor (reads cost nothing more)."""

    __slots__ = ("name",)

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, state: Any, owner: type | None = None) -> Any:
        """The field of ``state``, built now (this descriptor itself on the class)."""
        if state is None:
            return self
        found = state.__dict__
        payload = found.get("_payload")
        if payload is None:  # another thread built the last field just now
            return found[self.name]
        built = _build(payload, found["_base"], found["_pending"][self.name])
        value = found.setdefault(self.name, built)  # a racing thread's value wins
        if value is built:
            found["_left"] -= 1
            if not found["_left"]:
                found.pop("_payload", None)  # every field is built: the payload may go
        return value


class LazyStepResult(StepResult):
    """A :class:`StepResult` read from a frame payload by a :class:`FrameLayout`.

    Each array field, and each entity map (``uav``, ``radar``, ``target``, all its arrays
    at once), is built on its first read and kept; it reads exactly as the eagerly decoded
    one (same dtypes, shapes, values, read-only arrays, key order). ``events`` is decoded at
    once, because it is checked before the frame is handed over. The payload is kept until
    every field is built.
    """

    obs = _BuiltOnRead()
    reward = _BuiltOnRead()
    terminated = _BuiltOnRead()
    truncated = _BuiltOnRead()
    episode = _BuiltOnRead()
    episode_step = _BuiltOnRead()
    reset = _BuiltOnRead()
    uav = _BuiltOnRead()
    radar = _BuiltOnRead()
    target = _BuiltOnRead()


def _blob_pattern(prefix: bytes, fields: Mapping[str, Any], suffix: bytes
                  ) -> tuple[re.Pattern[bytes], dict[str, tuple[_Placed, ...]], int]:
    """A pattern of ``prefix``, then each field of ``fields`` (its key, then its typed blob,
    or its map of typed blobs) as :func:`~acs_bridge.schema.encode` writes them with any
    data, then ``suffix``; where each field's arrays lie in a match; the match's length.

    ``fields`` maps a key to an :data:`ArraySpec` or to a map of key to :data:`ArraySpec`.
    """
    parts, placed, literal, offset = [], {}, prefix, 0
    for name, spec in fields.items():
        literal += packed(name)
        entries = spec.items() if isinstance(spec, Mapping) else [(None, spec)]
        if isinstance(spec, Mapping):
            literal += map_header(len(spec))
        blobs = []
        for key, (dtype, shape) in entries:
            literal += (b"" if key is None else packed(key)) + blob_header(dtype, shape)
            size = math.prod(shape) * dtype.itemsize
            offset += len(literal)
            blobs.append((key, dtype, tuple(shape), offset, offset + size))
            parts.append(re.escape(literal) + b".{%d}" % size)
            offset, literal = offset + size, b""
        placed[name] = tuple(blobs)
    parts.append(re.escape(literal + suffix))
    return re.compile(b"".join(parts), re.DOTALL), placed, offset + len(literal + suffix)


def _state_fields(arrays: Mapping[str, ArraySpec]) -> dict[str, Any]:
    """The state's fields in :data:`WIRE_ORDER`: an array's spec, or an entity's map of them."""
    fields: dict[str, Any] = {}
    for name in WIRE_ORDER:
        group, _, key = name.partition(".")
        if key:
            fields.setdefault(group, {})[key] = arrays[name]
        else:
            fields[name] = arrays[name]
    return fields


class FrameLayout:
    """The bytes of a frame whose arrays have known dtypes and shapes, as
    :meth:`Frame.to_bytes` writes it: :meth:`read` finds every typed blob of such a frame by
    comparing bytes, and builds none.

    ``arrays`` maps every name of :data:`WIRE_ORDER` to its spec, ``applied`` the keys of
    ``applied`` (``velocity``, ``direction``, ``source``) to theirs.
    """

    def __init__(self, arrays: Mapping[str, ArraySpec], applied: Mapping[str, ArraySpec]
                 ) -> None:
        fields = _state_fields(arrays)
        self._head = (map_header(7 + len(fields) + 2) + packed("protocol")
                      + packed(PROTOCOL_VERSION) + packed("kind") + packed("frame")
                      + packed("sim"))
        self._no_applied = packed("applied") + packed(None)
        try:
            self._body, self._state, _ = _blob_pattern(b"", fields, packed("events"))
            self._applied, placed, self._applied_size = _blob_pattern(
                packed("applied") + map_header(len(applied)), applied, b"")
        except OverflowError:  # an array too large for a pattern: read every frame eagerly
            self._body = None
            return
        self._applied_blobs = [blobs[0] for blobs in placed.values()]

    def read(self, payload: bytes) -> Frame | None:
        """The frame in ``payload``, its arrays not built yet, or None unless ``payload`` is
        a well-formed frame of exactly this layout (then decode it eagerly: it may be valid
        in another layout, or be refused with the reason the eager decoder gives).

        The frame's fields have their msgpack types and its arrays their dtypes and shapes;
        its events are decoded but not checked.
        """
        if type(payload) is not bytes or self._body is None or not payload.startswith(
                self._head):
            return None
        try:
            return self._read(payload)
        except Exception:  # not a frame of this layout: the eager decoder says what it is
            return None

    def _read(self, payload: bytes) -> Frame | None:
        """:meth:`read`, raising where the payload is not a frame of this layout."""
        start = len(self._head)
        head, base = unpack_values(payload, start, 9, start + _HEAD_BYTES)
        sim, run, seq, tick, time_s = head[0::2]
        if (head[1::2] != _HEAD_KEYS or type(sim) is not str or type(run) is not str
                or type(seq) is not int or seq < 0 or type(tick) is not int
                or type(time_s) not in (int, float)):
            return None
        body = self._body.match(payload, base)
        if body is None:
            return None
        applied, events_stop = self._applied_at(payload)
        events = unpack_exact(payload, body.end(), events_stop)
        if type(events) is not list:
            return None
        state = LazyStepResult.__new__(LazyStepResult)
        state.__dict__.update(_pending=self._state, _payload=payload, _base=base,
                              _left=len(self._state), events=events)
        return Frame(sim, tick, float(time_s), state, *applied, run=run, seq=seq)

    def _applied_at(self, payload: bytes) -> tuple[tuple[np.ndarray | None, ...], int]:
        """The ``applied`` arrays at the end of ``payload`` (Nones for a nil ``applied``)
        and where the events before them stop; raises ValueError if neither is there."""
        end = len(payload) - self._applied_size
        if end > 0 and self._applied.fullmatch(payload, end):
            return tuple(_array(payload, end, placed) for placed in self._applied_blobs), end
        if payload.endswith(self._no_applied):
            return (None, None, None), len(payload) - len(self._no_applied)
        raise ValueError("no applied map of this layout")
