"""UAVs reserved for agents (``acs-server --assign``): parsing, checks, the columns sent; an
agent left no UAV says so and exits 2."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from support import DEADLINE_S

from acs_bridge.assignment import (
    check_assignment,
    check_commands_some,
    merge_assignments,
    not_assigned,
    own_columns,
    parse_assignment,
)

UAVS = ("uav_0", "uav_1", "uav_2")


def test_parse_and_merge() -> None:
    assert parse_assignment("alpha=uav_0, uav_1") == ("alpha", ("uav_0", "uav_1"))
    for bad in ("alpha", "=uav_0", "alpha=", "al/pha=uav_0"):
        with pytest.raises(ValueError):
            parse_assignment(bad)
    assert merge_assignments([("a", ("uav_0",)), ("b", ("uav_2",)), ("a", ("uav_1",))]) == {
        "a": ("uav_0", "uav_1"), "b": ("uav_2",)}


def test_unknown_and_doubly_assigned_uavs_are_refused() -> None:
    with pytest.raises(ValueError, match="no UAV 'uav_7'"):
        check_assignment({"a": ("uav_7",)}, UAVS)
    with pytest.raises(ValueError, match="assigned to 'a' and 'b'"):
        check_assignment({"a": ("uav_0",), "b": ("uav_0",)}, UAVS)


def test_reserved_uavs_belong_to_their_agent_and_the_rest_to_all() -> None:
    book = {"a": ("uav_0",), "b": ("uav_1",)}
    assert not_assigned(book, "a", UAVS) == ("uav_1",)
    assert not_assigned(book, "c", UAVS) == ("uav_0", "uav_1")
    assert not_assigned({}, "c", UAVS) == ()


def test_a_client_sends_the_columns_of_its_uavs() -> None:
    velocity = np.array([[10.0, 11.0, 12.0]])
    direction = np.arange(9.0).reshape(1, 3, 3)
    v, d, uavs = own_columns({"a": ("uav_0",), "b": ("uav_1",)}, "b", UAVS, velocity,
                             direction)
    assert uavs == ("uav_1", "uav_2")
    assert v.tolist() == [[11.0, 12.0]] and d.tolist() == direction[:, 1:].tolist()
    v, _, uavs = own_columns({}, "b", UAVS, velocity, direction)
    assert uavs == UAVS and v is velocity


def test_an_agent_left_no_uav_is_told_whose_they_are() -> None:
    assignment = {"alpha": ("uav_0", "uav_1"), "bravo": ("uav_2",)}
    assert check_commands_some(assignment, "alpha", UAVS) == ("uav_0", "uav_1")
    assert check_commands_some({"alpha": ("uav_0",)}, "agent", UAVS) == ("uav_1", "uav_2")
    with pytest.raises(ValueError, match="alpha: uav_0, uav_1; bravo: uav_2"):
        check_commands_some(assignment, "agent", UAVS)


def test_acs_agent_owning_nothing_exits_2_before_flying(endpoint: str, start_server) -> None:
    start_server(endpoint, "--scenario", "wargame", "--agents", "3",
                 "--assign", "alpha=uav_0,uav_1", "--assign", "bravo=uav_2", sim="owns")
    done = subprocess.run([sys.executable, "-m", "apps.agent", "--sim", "owns", "--connect",
                           endpoint, "--agent", "agent", "--max-ticks", "5"],
                          capture_output=True, text=True, timeout=DEADLINE_S)
    assert done.returncode == 2, done.stderr
    assert "agent 'agent' may command no UAV" in done.stderr
    assert "--agent NAME" in done.stderr and "Traceback" not in done.stderr
