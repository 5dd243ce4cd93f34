"""Frame events: every kind the gateway and the built-in engines emit, and one constructor each.

An event is a plain map with ``world`` (0..K-1, or :data:`GATEWAY_WORLD` for a gateway event
that concerns no single world) and ``kind``, then the kind's own keys (docs/protocol.md,
section 4.6). This module is the one place the kinds are spelled: engines build events with
the constructors below and consumers compare ``event["kind"]`` with :class:`EventKind`
members (a ``str`` enum, so a kind decoded from the wire compares and hashes as its member).
Each constructor returns a plain ``dict`` of built-in types, keys in the documented order, so
its wire bytes are fixed; readers must still ignore kinds they do not know.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from enum import StrEnum
from typing import Any

from acs_bridge.schema import clip_reason

Event = dict[str, Any]
"""One event, as it travels in ``frame.events``."""

GATEWAY_WORLD = -1
"""``world`` of a gateway event (it concerns no single world)."""


class EventKind(StrEnum):
    """The ``kind`` of an event."""

    RESET = "reset"
    """Engine: the world was auto-reset on this step (``episode``)."""
    ARRIVAL = "arrival"
    """Engine: a target was found (``uav`` credited, ``target`` index)."""
    DETECTION = "detection"
    """Engine: a UAV entered a radar's range (``uav``, ``radar`` index)."""
    COLLISION = "collision"
    """Engine: two UAVs came into contact (``uav``, ``other``)."""
    EPISODE_END = "episode_end"
    """Engine: the episode ended on this step (``reason``, ``steps``, ``arrivals``,
    ``detected_uavs``)."""
    REFUSED_COMMAND = "refused_command"
    """Gateway: a command was refused (``agent``, ``code``, ``reason``, ``tick``)."""
    REFUSED_RESET = "refused_reset"
    """Gateway: a reset request was refused (``agent``, ``code``, ``reason``, ``tick``)."""
    COMMAND_TIMEOUT = "command_timeout"
    """Gateway: UAVs without a command for ``tick`` were held (``uavs``, ``tick``)."""
    OWNER_CONFLICT = "owner_conflict"
    """Gateway: a command for UAVs another agent owns was refused (``agent`` refused,
    ``owner``, ``uavs``, ``tick``)."""
    DUPLICATE_AGENT = "duplicate_agent"
    """Gateway: a second Zenoh session claimed an agent id another one holds (``agent``,
    ``sessions``: the holders, first first; ``tick``)."""
    EVENTS_DROPPED = "events_dropped"
    """Gateway: gateway events beyond the per-frame cap were left out (``count``, ``kinds``:
    how many of each kind)."""


REFUSALS = (EventKind.REFUSED_COMMAND, EventKind.REFUSED_RESET)
"""The kinds :func:`refusal` builds."""

_INT = (int,)
_TEXT = (str,)
_MAYBE_TEXT = (str, type(None))
_MAYBE_INT = (int, type(None))
FIELDS: dict[EventKind, dict[str, tuple[type, ...]]] = {
    EventKind.RESET: {"episode": _INT},
    EventKind.ARRIVAL: {"uav": _TEXT, "target": _INT},
    EventKind.DETECTION: {"uav": _TEXT, "radar": _INT},
    EventKind.COLLISION: {"uav": _TEXT, "other": _TEXT},
    EventKind.EPISODE_END: {"reason": _TEXT, "steps": _INT, "arrivals": _INT,
                            "detected_uavs": _INT},
    EventKind.REFUSED_COMMAND: {"agent": _MAYBE_TEXT, "code": _TEXT, "reason": _TEXT,
                                "tick": _MAYBE_INT},
    EventKind.REFUSED_RESET: {"agent": _MAYBE_TEXT, "code": _TEXT, "reason": _TEXT,
                              "tick": _MAYBE_INT},
    EventKind.COMMAND_TIMEOUT: {"uavs": (list,), "tick": _INT},
    EventKind.OWNER_CONFLICT: {"agent": _TEXT, "owner": _TEXT, "uavs": (list,), "tick": _INT},
    EventKind.DUPLICATE_AGENT: {"agent": _TEXT, "sessions": (list,), "tick": _INT},
    EventKind.EVENTS_DROPPED: {"count": _INT, "kinds": (dict,)},
}
"""The fields (and their msgpack types) every event of a known kind carries; a receiver
refuses a frame whose known events lack one (:func:`check_event`)."""

_KINDS = {kind.value: kind for kind in EventKind}


def check_event(event: object, n_worlds: int) -> str | None:
    """Why ``event`` is not a well-formed event of a frame of ``n_worlds`` worlds, or None.

    Every event is a map with an int ``world`` (-1 or 0..K-1) and a str ``kind``; one of a
    kind listed in :data:`FIELDS` also has those fields with those types (a bool is not an
    int). Unknown kinds pass: readers ignore them."""
    if not isinstance(event, dict):
        return "an event is not a map"
    world, kind = event.get("world"), event.get("kind")
    if type(world) is not int or not GATEWAY_WORLD <= world < n_worlds:
        return f"event world must be -1 or 0..{n_worlds - 1}"
    if not isinstance(kind, str):
        return "event kind must be a string"
    for name, types in FIELDS.get(_KINDS.get(kind), {}).items():  # type: ignore[arg-type]
        value = event.get(name)
        if name not in event or not isinstance(value, types) or (
                isinstance(value, bool) and bool not in types):
            return f"{kind} event lacks a valid {name!r}"
    return None


def reset(world: int, episode: int) -> Event:
    """``reset``: world ``world`` starts episode ``episode``."""
    return {"world": int(world), "kind": EventKind.RESET.value, "episode": int(episode)}


def arrival(world: int, uav: str, target: int) -> Event:
    """``arrival``: ``uav`` is credited with finding target index ``target``."""
    return {"world": int(world), "kind": EventKind.ARRIVAL.value, "uav": uav,
            "target": int(target)}


def detection(world: int, uav: str, radar: int) -> Event:
    """``detection``: ``uav`` entered the range of radar index ``radar``."""
    return {"world": int(world), "kind": EventKind.DETECTION.value, "uav": uav,
            "radar": int(radar)}


def collision(world: int, uav: str, other: str) -> Event:
    """``collision``: ``uav`` (the lower index) and ``other`` came into contact."""
    return {"world": int(world), "kind": EventKind.COLLISION.value, "uav": uav,
            "other": other}


def episode_end(world: int, terminated: bool, steps: int, arrivals: int,
                detected_uavs: int) -> Event:
    """``episode_end``: the episode ended by reaching its goal (``terminated``) or its step
    limit, after ``steps`` steps, ``arrivals`` targets found, ``detected_uavs`` UAVs seen."""
    return {"world": int(world), "kind": EventKind.EPISODE_END.value,
            "reason": "terminated" if terminated else "truncated", "steps": int(steps),
            "arrivals": int(arrivals), "detected_uavs": int(detected_uavs)}


def refusal(kind: EventKind, agent: str | None, code: str, reason: str,
            tick: int | None) -> Event:
    """``refused_command`` or ``refused_reset`` (``kind``): the fields of the error message
    the gateway answered with (``agent`` and ``tick`` are None for a reset)."""
    kind = EventKind(kind)
    if kind not in REFUSALS:
        raise ValueError(f"{kind.value!r} is not a refusal kind; those are "
                         f"{[k.value for k in REFUSALS]}")
    return {"world": GATEWAY_WORLD, "kind": kind.value, "agent": agent, "code": code,
            "reason": clip_reason(reason), "tick": tick}


def command_timeout(uavs: Sequence[str], tick: int) -> Event:
    """``command_timeout``: ``uavs`` had no valid command for ``tick`` and were held."""
    return {"world": GATEWAY_WORLD, "kind": EventKind.COMMAND_TIMEOUT.value, "uavs": uavs,
            "tick": tick}


def owner_conflict(agent: str, owner: str, uavs: Sequence[str], tick: int) -> Event:
    """``owner_conflict``: ``agent``'s command for ``uavs`` (at server tick ``tick``) was
    refused because ``owner`` commands them and its lease has not run out."""
    return {"world": GATEWAY_WORLD, "kind": EventKind.OWNER_CONFLICT.value, "agent": agent,
            "owner": owner, "uavs": list(uavs), "tick": int(tick)}


def duplicate_agent(agent: str, sessions: Sequence[str], tick: int) -> Event:
    """``duplicate_agent``: Zenoh ``sessions`` (first first) all claim agent id ``agent``."""
    return {"world": GATEWAY_WORLD, "kind": EventKind.DUPLICATE_AGENT.value, "agent": agent,
            "sessions": list(sessions), "tick": int(tick)}


def events_dropped(kinds: Mapping[str, int]) -> Event:
    """``events_dropped``: ``kinds`` counts the gateway events of each kind left out of this
    frame by the per-frame cap."""
    return {"world": GATEWAY_WORLD, "kind": EventKind.EVENTS_DROPPED.value,
            "count": int(sum(kinds.values())), "kinds": dict(kinds)}
