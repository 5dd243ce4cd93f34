"""Event constructors: plain maps of built-in types, keys in the documented order."""

from __future__ import annotations

import numpy as np
import pytest

from acs_bridge import events
from acs_bridge.events import EventKind
from acs_bridge.schema import decode, encode


def test_each_constructor_gives_the_documented_map() -> None:
    built = [
        events.reset(np.int64(1), np.int32(4)),
        events.arrival(0, "uav_1", np.int64(2)),
        events.detection(2, "uav_0", np.int64(0)),
        events.collision(0, "uav_0", "uav_2"),
        events.episode_end(0, np.bool_(True), np.int32(125), np.int64(3), np.int64(1)),
        events.refusal(EventKind.REFUSED_COMMAND, "doc_agent", "version", "why", 3),
        events.refusal(EventKind.REFUSED_RESET, None, "bad_value", "why", None),
        events.command_timeout(["uav_1"], 1),
        events.owner_conflict("b", "a", ("uav_0",), np.int64(7)),
        events.duplicate_agent("a", ("s1", "s2"), np.int64(9)),
        events.events_dropped({"refused_command": 3}),
    ]
    assert built == [
        {"world": 1, "kind": "reset", "episode": 4},
        {"world": 0, "kind": "arrival", "uav": "uav_1", "target": 2},
        {"world": 2, "kind": "detection", "uav": "uav_0", "radar": 0},
        {"world": 0, "kind": "collision", "uav": "uav_0", "other": "uav_2"},
        {"world": 0, "kind": "episode_end", "reason": "terminated", "steps": 125,
         "arrivals": 3, "detected_uavs": 1},
        {"world": -1, "kind": "refused_command", "agent": "doc_agent", "code": "version",
         "reason": "why", "tick": 3},
        {"world": -1, "kind": "refused_reset", "agent": None, "code": "bad_value",
         "reason": "why", "tick": None},
        {"world": -1, "kind": "command_timeout", "uavs": ["uav_1"], "tick": 1},
        {"world": -1, "kind": "owner_conflict", "agent": "b", "owner": "a", "uavs": ["uav_0"],
         "tick": 7},
        {"world": -1, "kind": "duplicate_agent", "agent": "a", "sessions": ["s1", "s2"],
         "tick": 9},
        {"world": -1, "kind": "events_dropped", "count": 3, "kinds": {"refused_command": 3}},
    ]
    assert [list(e) for e in built] == [list(e) for e in decode(encode(
        "frame", {"events": built}))["events"]], "key order survives the wire"
    for event in built:
        assert all(type(v) in (int, str, list, dict, type(None)) for v in event.values()), event
        assert events.check_event(event, 3) is None, event
    assert events.episode_end(0, False, 1, 0, 0)["reason"] == "truncated"
    assert {e["kind"] for e in built} == set(EventKind)


def test_a_decoded_kind_matches_its_member() -> None:
    assert EventKind.EPISODE_END == "episode_end" and {EventKind.ARRIVAL: 1}["arrival"] == 1
    with pytest.raises(ValueError, match="not a refusal kind"):
        events.refusal(EventKind.RESET, None, "x", "y", None)
