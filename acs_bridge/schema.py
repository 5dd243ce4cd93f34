"""The wire schema: msgpack encoding, typed array blobs and the shape of every message.

This is the only module that imports msgpack. Every message is a msgpack map that carries
``protocol`` (the version below) and ``kind``. Arrays travel as typed blobs, maps with exactly
the keys ``dtype`` (one of :data:`DTYPES`), ``shape`` (list of ints) and ``data`` (raw
little-endian bytes, C order). ``docs/protocol.md`` is the full specification.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import msgpack
import numpy as np

PROTOCOL_VERSION = 2
"""Version of the wire protocol; a message with another version is refused. Version 2 added
the run id, the frame's ``seq``, the ``history`` queryable and message, UAV ownership and
the size caps (docs/protocol.md, section 11)."""

MAX_REASON_CHARS = 256
"""Longest ``reason`` of an error message or refusal event; longer ones are cut."""

_REPR_CHARS = 40
"""Longest excerpt of a received value quoted in a reason (:func:`short_repr`)."""

DTYPES: dict[str, np.dtype] = {
    "float32": np.dtype("<f4"),
    "float64": np.dtype("<f8"),
    "int32": np.dtype("<i4"),
    "int64": np.dtype("<i8"),
    "uint8": np.dtype("|u1"),
    "bool": np.dtype("|b1"),
}
"""Array dtypes allowed on the wire, by their wire name."""

_DTYPE_NAMES = {dtype: name for name, dtype in DTYPES.items()}

KINDS = ("info", "reset", "frame", "command", "error", "weights", "history")
"""Every message kind the protocol defines."""


class ProtocolError(ValueError):
    """A message that breaks the protocol; ``code`` is a stable machine-readable reason."""

    def __init__(self, code: str, reason: str) -> None:
        reason = clip_reason(reason)
        super().__init__(f"{code}: {reason}")
        self.code = code
        self.reason = reason
        """Why, at most :data:`MAX_REASON_CHARS` characters."""


def short_repr(value: Any) -> str:
    """``repr(value)`` cut to a few dozen characters, computed without building the repr of a
    huge value (a 10 MB string in a field must not become a 40 MB reason)."""
    if isinstance(value, str | bytes | bytearray) and len(value) > _REPR_CHARS:
        return f"{value[:_REPR_CHARS]!r}... ({len(value)} long)"
    if isinstance(value, list | tuple | dict) and len(value) > 8:
        return f"<{type(value).__name__} of {len(value)} items>"
    text = repr(value)
    return text if len(text) <= _REPR_CHARS else text[:_REPR_CHARS] + "..."


def clip_reason(reason: str) -> str:
    """``reason`` cut to :data:`MAX_REASON_CHARS` characters (an ellipsis marks a cut)."""
    return reason if len(reason) <= MAX_REASON_CHARS else reason[:MAX_REASON_CHARS - 3] + "..."


_VIEW_MIN_BYTES = 4096
"""Arrays of at least this many bytes are handed to msgpack as a buffer view, not a copy."""


def _to_wire(value: Any) -> Any:
    """Msgpack ``default`` hook: numpy arrays become typed blobs, numpy scalars plain values.

    Large arrays are packed straight from their memory (a ``memoryview``, which msgpack
    writes as the same ``bin`` as the bytes of ``tobytes()``), saving a copy per array.
    """
    if isinstance(value, np.ndarray):
        dtype = value.dtype
        name = _DTYPE_NAMES.get(dtype.newbyteorder("<") if dtype.byteorder == ">" else dtype)
        if name is None:
            raise TypeError(f"dtype {value.dtype} cannot travel on the wire; "
                            f"use one of {list(DTYPES)}")
        data = np.ascontiguousarray(value, dtype=DTYPES[name])
        blob = memoryview(data) if data.nbytes >= _VIEW_MIN_BYTES else data.tobytes()
        return {"dtype": name, "shape": list(data.shape), "data": blob}
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} cannot be encoded")


def _from_wire(obj: dict) -> Any:
    """Msgpack ``object_hook``: typed blobs become read-only numpy arrays.

    Called for every map of every message, so it is written for speed: explicit key tests
    and a plain loop over the shape instead of set comparisons and generators.
    """
    if len(obj) != 3 or "data" not in obj or "shape" not in obj or "dtype" not in obj:
        return obj
    dtype = DTYPES.get(obj["dtype"])
    if dtype is None:
        raise ProtocolError("bad_dtype", f"array dtype {short_repr(obj['dtype'])} is not one "
                            f"of {list(DTYPES)}")
    shape = obj["shape"]
    if type(shape) is not list and not isinstance(shape, list):
        raise ProtocolError("malformed", f"array shape {short_repr(shape)} is not a list of "
                            "sizes")
    for size in shape:
        if type(size) is not int or size < 0:
            raise ProtocolError("malformed", f"array shape {short_repr(shape)} is not a list "
                                "of sizes")
    data = obj["data"]
    if type(data) is not bytes and not isinstance(data, bytes | bytearray):
        raise ProtocolError("malformed", "array data is not a binary blob")
    expected = math.prod(shape) * dtype.itemsize
    if len(data) != expected:
        raise ProtocolError(
            "malformed", f"array of shape {shape} and dtype {obj['dtype']} needs {expected} bytes, "
            f"got {len(data)}")
    return np.ndarray(shape, dtype, data)  # a read-only view, as np.frombuffer(...).reshape


def encode(kind: str, body: Mapping[str, Any]) -> bytes:
    """Encode one message of ``kind`` with the fields in ``body``; adds version and kind."""
    if kind not in KINDS:
        raise ValueError(f"unknown message kind {kind!r}")
    message = {"protocol": PROTOCOL_VERSION, "kind": kind, **body}
    return msgpack.packb(message, default=_to_wire, use_bin_type=True)


def decode(payload: bytes, expected_kind: str | None = None) -> dict[str, Any]:
    """Decode and check one message; raises :class:`ProtocolError` naming what is wrong."""
    try:
        message = msgpack.unpackb(payload, object_hook=_from_wire, raw=False,
                                  strict_map_key=True)
    except ProtocolError:
        _check_version(_unpack_plain(payload))  # another version's arrays may differ
        raise
    except Exception as exc:  # msgpack raises several unrelated types on garbage
        raise ProtocolError("malformed", f"payload is not valid msgpack ({exc})") from None
    _check_version(message)
    kind = message.get("kind")
    if kind not in KINDS:
        raise ProtocolError("bad_kind", f"unknown message kind {short_repr(kind)}")
    if expected_kind is not None and kind != expected_kind:
        raise ProtocolError("bad_kind", f"expected a {expected_kind!r} message, got "
                            f"{short_repr(kind)}")
    return message


def packed(value: Any) -> bytes:
    """The msgpack bytes :func:`encode` writes for a plain ``value`` (a key, a number)."""
    return msgpack.packb(value, use_bin_type=True)


def map_header(size: int) -> bytes:
    """The bytes that open a msgpack map of ``size`` entries (the entries follow)."""
    return msgpack.Packer().pack_map_header(size)


def blob_header(dtype: np.dtype, shape: Sequence[int]) -> bytes:
    """The bytes :func:`encode` writes for a typed blob of ``dtype`` and ``shape`` before its
    data: a reader that finds them knows the blob's dtype, shape and byte length at once."""
    size = math.prod(shape) * dtype.itemsize
    blob = packed({"dtype": _DTYPE_NAMES[dtype], "shape": list(shape), "data": bytes(size)})
    return blob[:len(blob) - size]


def unpack_values(payload: bytes, start: int, count: int, stop: int) -> tuple[list[Any], int]:
    """The ``count`` msgpack values that follow each other from ``payload[start]``, decoded
    as :func:`decode` does (typed blobs become arrays), and the offset after the last.

    Reads no further than ``stop``; raises (msgpack's errors, :class:`ProtocolError`) where
    the bytes are not such values (``OutOfData`` where they run past ``stop``).
    """
    unpacker = msgpack.Unpacker(object_hook=_from_wire, raw=False, strict_map_key=True)
    unpacker.feed(memoryview(payload)[start:stop])
    values = [unpacker.unpack() for _ in range(count)]
    return values, start + unpacker.tell()


def unpack_exact(payload: bytes, start: int, stop: int) -> Any:
    """The one msgpack value that fills ``payload[start:stop]`` exactly, decoded as
    :func:`decode` does; raises (msgpack's errors, :class:`ProtocolError`) otherwise."""
    return msgpack.unpackb(payload[start:stop], object_hook=_from_wire, raw=False,
                           strict_map_key=True)


def _unpack_plain(payload: bytes) -> Any:
    """Unpack without turning blobs into arrays (used on the error path only)."""
    try:
        return msgpack.unpackb(payload, raw=False, strict_map_key=False)
    except Exception:
        return None


def _check_version(message: Any) -> None:
    """Raise unless ``message`` is a map whose ``protocol`` is exactly this version."""
    if not isinstance(message, dict):
        raise ProtocolError("malformed", "a message must be a msgpack map")
    version = message.get("protocol")
    if type(version) is not int or version != PROTOCOL_VERSION:
        raise ProtocolError("version",
                            f"protocol version {short_repr(version)} is not supported (this "
                            f"side speaks {PROTOCOL_VERSION})")


def field(message: Mapping[str, Any], name: str, types: type | tuple[type, ...]) -> Any:
    """Return ``message[name]`` if present and of ``types``, else raise ``ProtocolError``."""
    if name not in message:
        raise ProtocolError("malformed", f"{message.get('kind', 'message')} lacks field {name!r}")
    value = message[name]
    if isinstance(value, bool) and bool not in (types if isinstance(types, tuple) else (types,)):
        raise ProtocolError("malformed", f"field {name!r} must not be a boolean")
    if not isinstance(value, types):
        expected = (types.__name__ if isinstance(types, type)
                    else "/".join(t.__name__ for t in types))
        raise ProtocolError("malformed",
                            f"field {name!r} must be {expected}, got {type(value).__name__}")
    return value


def array_field(message: Mapping[str, Any], name: str, shape: tuple[int, ...],
                kinds: str = "f") -> np.ndarray:
    """Return the array ``message[name]``, checked for ``shape`` and dtype kind (``f``, ``b``)."""
    value = field(message, name, np.ndarray)
    if value.dtype.kind not in kinds:
        raise ProtocolError("bad_dtype",
                            f"field {name!r} has dtype {_DTYPE_NAMES[value.dtype]}, "
                            f"expected kind {kinds!r}")
    if value.shape != shape:
        raise ProtocolError("bad_shape",
                            f"field {name!r} has shape {list(value.shape)}, expected {list(shape)}")
    return value
