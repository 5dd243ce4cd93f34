"""Junk for the fuzz tests: mutations of real messages that a receiver must refuse.

Each mutator takes a real message, decoded as plain msgpack (typed arrays left as their
``dtype``/``shape``/``data`` maps), and a ``numpy`` generator, and returns payload bytes that
are *not* a valid message of the receiver's simulation and run: broken msgpack, another
version or kind, a field missing or of the wrong type, a misshapen array, a malformed event,
another simulation or run. (A mutation that stays a valid message of the same run would be
a forgery, which only access control can stop: docs/protocol.md, section 3.3.)
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any

import msgpack
import numpy as np

Message = dict[str, Any]
Mutator = Callable[[Message, np.random.Generator], bytes]

ARRAY_KEYS = {"dtype", "shape", "data"}


def plain(payload: bytes) -> Message:
    """A payload decoded without turning typed arrays into numpy arrays."""
    return msgpack.unpackb(payload, raw=False)


def pack(message: Any) -> bytes:
    return msgpack.packb(message, use_bin_type=True)


def _arrays(message: Message, prefix: str = "") -> list[tuple[Message, str]]:
    """(parent map, key) of every typed array, at any depth."""
    out = []
    for key, value in message.items():
        if isinstance(value, dict) and set(value) == ARRAY_KEYS:
            out.append((message, key))
        elif isinstance(value, dict):
            out += _arrays(value, f"{prefix}{key}.")
    return out


def _pick(seq: list, rng: np.random.Generator) -> Any:
    return seq[int(rng.integers(len(seq)))]


def random_bytes(message: Message, rng: np.random.Generator) -> bytes:
    """Bytes that are rarely msgpack, and never a message."""
    data = rng.integers(0, 256, int(rng.integers(0, 64)), dtype=np.uint8).tobytes()
    return data if not data or data[0] not in range(0x80, 0x90) else b"\xc1" + data


def truncated(message: Message, rng: np.random.Generator) -> bytes:
    """A real message cut short."""
    payload = pack(message)
    return payload[:int(rng.integers(0, len(payload)))]


def wrong_version(message: Message, rng: np.random.Generator) -> bytes:
    m = dict(message)
    m["protocol"] = _pick([1, 3, 0, -2, "2", 2.0, True, None, [2], "x" * 5000], rng)
    return pack(m)


def wrong_kind(message: Message, rng: np.random.Generator) -> bytes:
    m = dict(message)
    others = [k for k in ("info", "reset", "frame", "command", "error", "weights", "history",
                          "nope", "") if k != m.get("kind")]
    m["kind"] = _pick([*others, 7, None, ["frame"]], rng)
    return pack(m)


OPTIONAL = ("protocol", "kind", "applied", "pace_ticks", "agent", "tick", "command_tick",
            "sender")
"""Fields whose absence leaves a valid message (or is tested elsewhere)."""


def missing_field(message: Message, rng: np.random.Generator) -> bytes:
    m = dict(message)
    required = [k for k in m if k not in OPTIONAL and m[k] is not None]
    del m[_pick(required, rng)]
    return pack(m)


def wrong_type(message: Message, rng: np.random.Generator) -> bytes:
    """A field (not protocol or kind) replaced by a value of another msgpack type."""
    m = dict(message)
    key = _pick([k for k in m if k not in OPTIONAL], rng)
    old = m[key]
    numeric = isinstance(old, int | float) and not isinstance(old, bool)
    choices = [v for v in (True, 3.5, "s" * int(rng.integers(0, 300)), b"\x00\x01", [1, "a"],
                           {"a": {"b": {"c": []}}}, -1) if type(v) is not type(old)
               and not (numeric and type(v) in (int, float))]
    m[key] = _pick(choices, rng)
    return pack(m)


def misshapen_array(message: Message, rng: np.random.Generator, hows: int = 5) -> bytes:
    """One typed array with another shape, dtype or byte length (``hows`` 3: no shape or
    dtype change a decoder alone would accept)."""
    m = copy.deepcopy(message)
    parents = _arrays(m)
    parent, key = _pick(parents, rng)
    blob = dict(parent[key])
    shape = list(blob["shape"])
    how = int(rng.integers(5 - hows, 5))
    if how == 0 and shape:              # a dimension off by one (data to match)
        i = int(rng.integers(len(shape)))
        shape[i] += 1
        item = {"float32": 4, "float64": 8, "int32": 4, "int64": 8}.get(blob["dtype"], 1)
        blob["shape"], blob["data"] = shape, bytes(int(np.prod(shape)) * item)
    elif how == 1:                       # another dtype of the same size per element
        swap = {"float32": "int32", "int32": "float32", "float64": "int64", "int64": "float64",
                "uint8": "bool", "bool": "uint8"}
        blob["dtype"] = swap[blob["dtype"]]
    elif how == 2:                       # a wrong byte length
        blob["data"] = blob["data"] + b"\x00"
    elif how == 3:                       # an unknown dtype
        blob["dtype"] = _pick(["float16", "complex64", "", "f4"], rng)
    else:                                # not a list of sizes
        blob["shape"] = _pick([[-1], [True], "3", [1.5], None], rng)
    parent[key] = blob
    return pack(m)


def bad_event(message: Message, rng: np.random.Generator) -> bytes:
    """A frame whose events are not what section 4.6 says."""
    m = dict(message)
    m["events"] = _pick([
        "events", [1], [None], [{"kind": "arrival"}], [{"world": "0", "kind": "reset"}],
        [{"world": 10_000, "kind": "reset", "episode": 1}], [{"world": 0, "kind": 3}],
        [{"world": 0, "kind": "episode_end", "reason": "truncated", "steps": 5}],
        [{"world": 0, "kind": "reset", "episode": "one"}],
        [{"world": -1, "kind": "owner_conflict", "agent": "a", "owner": "b"}],
        [{"world": True, "kind": "reset", "episode": 1}]], rng)
    return pack(m)


def foreign(field: str, value: str) -> Mutator:
    """A valid-looking message of another simulation or run (``field`` set to ``value``)."""
    def mutate(message: Message, rng: np.random.Generator) -> bytes:
        return pack({**message, field: f"{value}{int(rng.integers(1000))}"})
    mutate.__name__ = f"foreign_{field}"
    return mutate


def flipped_foreign_run(message: Message, rng: np.random.Generator) -> bytes:
    """Bytes flipped in a frame of another run: whatever survives is of that run."""
    data = bytearray(pack({**message, "run": "f0e1d2c3"}))
    for _ in range(int(rng.integers(1, 8))):
        data[int(rng.integers(len(data)))] ^= int(rng.integers(1, 256))
    return bytes(data)


FRAME_MUTATORS: tuple[Mutator, ...] = (
    random_bytes, truncated, wrong_version, wrong_kind, missing_field, wrong_type,
    misshapen_array, bad_event, foreign("sim", "other"), foreign("run", "zz"),
    flipped_foreign_run)
"""What a frame receiver (agent, observer, visualiser) must refuse."""

ERROR_MUTATORS: tuple[Mutator, ...] = (
    random_bytes, truncated, wrong_version, wrong_kind, missing_field, wrong_type,
    foreign("sim", "other"))
"""What an error receiver must refuse (``wrong_type`` only touches typed fields)."""

def bad_blob(message: Message, rng: np.random.Generator) -> bytes:
    """A typed array no decoder accepts (byte length, unknown dtype, bad shape)."""
    return misshapen_array(message, rng, hows=3)


WEIGHTS_MUTATORS: tuple[Mutator, ...] = (
    random_bytes, truncated, wrong_version, wrong_kind, missing_field, wrong_type,
    bad_blob, foreign("sim", "other"))
"""What a weights receiver must refuse."""


def junk(template: Message, mutators: tuple[Mutator, ...], count: int,
         rng: np.random.Generator) -> list[bytes]:
    """``count`` mutations of ``template``, cycling through ``mutators``."""
    return [mutators[i % len(mutators)](template, rng) for i in range(count)]
