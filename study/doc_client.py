"""A client of the gateway written from docs/protocol.md alone: zenoh, msgpack and numpy.

Nothing here imports the project (no ``acs_bridge``, no ``sim_server``), so what works with
these helpers works for any program that follows the document. The foreign-client test
(tests/test_protocol_doc.py) and the worked example of the document
(:mod:`study.protocol_example`) both talk to a real server through them. Section numbers
refer to docs/protocol.md.
"""

from __future__ import annotations

import json
import math
from typing import Any

import msgpack
import numpy as np
import zenoh

VERSION = 2
"""The protocol version the document describes."""

WIRE_DTYPES = {"float32": "<f4", "float64": "<f8", "int32": "<i4", "int64": "<i8",
               "uint8": "|u1", "bool": "|b1"}
"""Wire dtype name -> numpy dtype (section 3.2)."""


def blob(array: Any, dtype: str) -> dict[str, Any]:
    """A typed array: little-endian, C order, exactly dtype/shape/data (section 3.2)."""
    data = np.ascontiguousarray(array, dtype=WIRE_DTYPES[dtype])
    return {"dtype": dtype, "shape": list(data.shape), "data": data.tobytes()}


def from_blob(obj: dict[str, Any]) -> Any:
    """Msgpack object hook: every map with exactly dtype/shape/data is an array."""
    if set(obj) != {"dtype", "shape", "data"}:
        return obj
    dtype = np.dtype(WIRE_DTYPES[obj["dtype"]])
    if len(obj["data"]) != math.prod(obj["shape"]) * dtype.itemsize:
        raise ValueError(f"typed array breaks the byte-length rule: {obj['shape']}")
    return np.frombuffer(obj["data"], dtype=dtype).reshape(obj["shape"])


def pack(message: Any) -> bytes:
    """One msgpack message, strings as ``str`` and bytes as ``bin`` (section 3.1)."""
    return msgpack.packb(message, use_bin_type=True)


def decode(payload: bytes) -> Any:
    """A payload decoded, typed arrays as read-only numpy arrays."""
    return msgpack.unpackb(payload, raw=False, object_hook=from_blob)


def unpack(payload: bytes, kind: str) -> dict[str, Any]:
    """A message of this version and of ``kind``, decoded; ``ValueError`` for anything else."""
    message = decode(payload)
    if not isinstance(message, dict) or message.get("protocol") != VERSION \
            or message.get("kind") != kind:
        raise ValueError(f"not a version-{VERSION} {kind} message: {str(message)[:200]}")
    return message


def command(sim: str, agent: str, tick: int, uavs: list[str], velocity: Any,
            direction: Any) -> bytes:
    """A command message of float32 arrays (section 4.4)."""
    return pack({"protocol": VERSION, "kind": "command", "sim": sim, "agent": agent,
                 "tick": tick, "uavs": uavs, "velocity": blob(velocity, "float32"),
                 "direction": blob(direction, "float32")})


def client_config(endpoint: str) -> zenoh.Config:
    """A client-mode session to one endpoint, multicast scouting off (section 1)."""
    config = zenoh.Config()
    config.insert_json5("mode", json.dumps("client"))
    config.insert_json5("connect/endpoints", json.dumps([endpoint]))
    config.insert_json5("scouting/multicast/enabled", "false")
    return config


def query(session: zenoh.Session, key: str, payload: bytes | None = None,
          timeout_s: float = 20.0) -> tuple[bool, bytes, str | None]:
    """One query that must get exactly one reply: (ok, payload, the reply's key or None)."""
    replies = list(session.get(key, payload=payload, timeout=timeout_s))
    if len(replies) != 1:
        raise RuntimeError(f"{key}: {len(replies)} replies, expected 1")
    reply = replies[0]
    if reply.ok is not None:
        return True, reply.ok.payload.to_bytes(), str(reply.ok.key_expr)
    return False, reply.err.payload.to_bytes(), None


# -- section 5: geodesy -----------------------------------------------------------------------

A_WGS84 = 6378137.0
"""WGS84 semi-major axis, m."""
F_WGS84 = 1 / 298.257223563
"""WGS84 flattening."""
E2 = F_WGS84 * (2 - F_WGS84)
"""WGS84 first eccentricity squared."""


def lla_to_ecef(lla: np.ndarray) -> np.ndarray:
    """Geodetic ``[lat, lon, height]`` (deg, deg, m) to ECEF metres, closed form."""
    lat, lon, h = np.radians(lla[..., 0]), np.radians(lla[..., 1]), lla[..., 2]
    n = A_WGS84 / np.sqrt(1 - E2 * np.sin(lat) ** 2)
    return np.stack([(n + h) * np.cos(lat) * np.cos(lon), (n + h) * np.cos(lat) * np.sin(lon),
                     (n * (1 - E2) + h) * np.sin(lat)], axis=-1)


def enu_rotation(lat_deg: float, lon_deg: float) -> np.ndarray:
    """``Rot`` of section 5: its columns are the east, north and up unit vectors in ECEF."""
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    return np.array([
        [-math.sin(lon), -math.sin(lat) * math.cos(lon), math.cos(lat) * math.cos(lon)],
        [math.cos(lon), -math.sin(lat) * math.sin(lon), math.cos(lat) * math.sin(lon)],
        [0.0, math.cos(lat), math.sin(lat)]])


def enu_to_ecef(origin: dict[str, float], enu: np.ndarray) -> np.ndarray:
    """``ecef0 + Rot · enu`` for ``info.origin`` (section 5)."""
    ecef0 = lla_to_ecef(np.array([origin["lat"], origin["lon"], origin["alt"]]))
    return ecef0 + enu @ enu_rotation(origin["lat"], origin["lon"]).T
