"""Checks a received frame against the simulation's ``info``: every array's dtype and shape.

:func:`~acs_bridge.messages.frame_from_bytes` checks a frame's fields and their msgpack
types; :func:`check_frame` checks what they hold against ``info`` (K worlds, N UAVs, R
radars, T targets, D observation values, docs/protocol.md section 4.3) and that every event
is well formed, so a consumer can index a frame it accepted without a further check.
:func:`read_frame` does both, and refuses a payload over the frame cap before decoding.

:func:`read_frame` first tries the frame's :class:`~acs_bridge.frame_layout.FrameLayout` for
``info``: a frame laid out as the built-in engines write it is then checked from its bytes
(every blob's dtype, shape and length, every field's type, every event) and its arrays are
built only when first read. Any other payload is decoded eagerly, as before, and accepted
or refused exactly as then: the layout only ever recognises frames the eager path accepts.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

from acs_bridge.engine import EngineInfo
from acs_bridge.events import check_event
from acs_bridge.frame_layout import FrameLayout
from acs_bridge.messages import Frame, frame_from_bytes
from acs_bridge.schema import ProtocolError

_T = TypeVar("_T")

_F32, _F64, _BOOL, _I32, _U8 = (np.dtype(t) for t in ("<f4", "<f8", "|b1", "<i4", "|u1"))


def expected_arrays(info: EngineInfo) -> dict[str, tuple[np.dtype, tuple[int, ...]]]:
    """Dotted name -> (dtype, shape) of every array of a frame of ``info`` (not ``applied``)."""
    k, n, r, t = info.n_worlds, info.n_agents, info.n_radars, info.n_targets
    out = {"obs": (_F32, (k, n, info.obs_size)), "reward": (_F32, (k, n)),
           "terminated": (_BOOL, (k,)), "truncated": (_BOOL, (k,)), "reset": (_BOOL, (k,)),
           "episode": (_I32, (k,)), "episode_step": (_I32, (k,)),
           "uav.vel_enu": (_F32, (k, n, 3)), "uav.status": (_U8, (k, n)),
           "radar.range_m": (_F32, (k, r)), "target.found": (_BOOL, (k, t))}
    for group, m in (("uav", n), ("radar", r), ("target", t)):
        out.update({f"{group}.{key}": (_F64, (k, m, 3)) for key in ("enu", "lla", "ecef")})
    return out


def expected_applied(info: EngineInfo) -> dict[str, tuple[np.dtype, tuple[int, ...]]]:
    """Name -> (dtype, shape) of the arrays of a stepped frame's ``applied`` map."""
    k, n = info.n_worlds, info.n_agents
    return {"velocity": (_F32, (k, n)), "direction": (_F32, (k, n, 3)), "source": (_U8, (k, n))}


_SPECS: dict[int, tuple[EngineInfo, Any]] = {}
"""The expected arrays of the last few ``info`` objects seen, by identity (a frame check then
costs no dict building)."""

_LAYOUTS: dict[int, tuple[EngineInfo, Any]] = {}
"""The frame layouts of the last few ``info`` objects seen, by identity."""


def _cached(cache: dict[int, tuple[EngineInfo, Any]], info: EngineInfo,
            make: Callable[[EngineInfo], _T]) -> _T:
    """``make(info)``, kept in ``cache`` for the next call with the same ``info`` object."""
    cached = cache.get(id(info))
    if cached is None or cached[0] is not info:
        if len(cache) >= 8:
            cache.clear()
        cached = cache[id(info)] = (info, make(info))
    return cached[1]


def _both_specs(info: EngineInfo) -> tuple[dict, dict]:
    return expected_arrays(info), expected_applied(info)


def _new_layout(info: EngineInfo) -> FrameLayout:
    return FrameLayout(expected_arrays(info), expected_applied(info))


def _specs(info: EngineInfo) -> tuple[dict, dict]:
    return _cached(_SPECS, info, _both_specs)


def _layout(info: EngineInfo) -> FrameLayout:
    return _cached(_LAYOUTS, info, _new_layout)


def _array(frame: Frame, name: str) -> object:
    group, _, key = name.partition(".")
    value = getattr(frame.state, group)
    if key:
        value = value.get(key)
    return value


def _check(name: str, value: object, dtype: np.dtype, shape: tuple[int, ...]) -> None:
    if not isinstance(value, np.ndarray):
        raise ProtocolError("malformed", f"frame field {name!r} is missing or not an array")
    if value.dtype != dtype or value.shape != shape:
        raise ProtocolError("bad_shape", f"frame field {name!r} is {value.dtype} "
                            f"{list(value.shape)}, expected {dtype} {list(shape)}")


def check_frame(frame: Frame, info: EngineInfo) -> None:
    """Raise :class:`ProtocolError` (``bad_shape``, ``malformed``) unless every array of
    ``frame`` has the dtype and shape ``info`` implies and every event is well formed."""
    arrays, applied_arrays = _specs(info)
    for name, (dtype, shape) in arrays.items():
        _check(name, _array(frame, name), dtype, shape)
    applied = (frame.applied_velocity, frame.applied_direction, frame.applied_source)
    if any(a is not None for a in applied):
        for value, (name, (dtype, shape)) in zip(applied, applied_arrays.items(),
                                                strict=True):
            _check(f"applied.{name}", value, dtype, shape)
    for event in frame.state.events:
        problem = check_event(event, info.n_worlds)
        if problem is not None:
            raise ProtocolError("malformed", problem)


def read_frame(payload: bytes, info: EngineInfo, max_bytes: int = 0,
               lazy: bool = True) -> Frame:
    """Decode and check one frame payload against ``info``; any fault is a
    :class:`ProtocolError` (``too_large`` for a payload over ``max_bytes``, when not 0).

    With ``lazy`` a frame in ``info``'s :class:`~acs_bridge.frame_layout.FrameLayout` is checked
    from its bytes and its arrays are built on first read; ``lazy`` False decodes every
    frame at once. Either way the same payloads are accepted, with the same contents.
    """
    if max_bytes and len(payload) > max_bytes:
        raise ProtocolError("too_large", f"frame of {len(payload)} bytes is over the "
                            f"{max_bytes}-byte cap")
    if lazy:
        frame = _layout(info).read(payload)
        if frame is not None and all(check_event(event, info.n_worlds) is None
                                     for event in frame.state.events):
            return frame
    try:
        frame = frame_from_bytes(payload)
    except ProtocolError:
        raise
    except Exception as exc:  # anything a hostile payload can make a decoder do
        raise ProtocolError("malformed", f"frame cannot be read ({type(exc).__name__})") from None
    check_frame(frame, info)
    return frame
