"""One owner per UAV: a second agent commanding the same UAVs is refused and both are told,
unless the first has been silent for a lease, or the server allows shared control.

Also the bounds on what one agent can make the server send: reasons cut to 256 characters,
at most 64 gateway events per frame, payloads over their cap refused unread.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from support import DEADLINE_S, Proc

from acs_bridge.client import Client, GatewayError
from acs_bridge.events import EventKind
from acs_bridge.messages import Command
from acs_bridge.schema import MAX_REASON_CHARS, encode

pytestmark = pytest.mark.e2e

SIM = "own"
N = 3


def east(k: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """A valid command for every UAV: 20 m/s due east."""
    return np.full((k, N), 20.0), np.tile([1.0, 0.0, 0.0], (k, N, 1))


def events_of(frame, kind: EventKind) -> list[dict]:
    return [e for e in frame.state.events if e["kind"] == kind]


def test_a_second_agent_is_refused_both_are_told_and_the_lease_hands_over(
        start_server, endpoint: str) -> None:
    start_server(endpoint, "--agents", str(N), "--lease", "1.0", "--command-timeout", "30",
                 sim=SIM)
    with Client(sim=SIM, connect=endpoint, agent="alpha") as alpha, \
            Client(sim=SIM, connect=endpoint, agent="bravo", session=alpha.session) as bravo:
        frame = alpha.reset(seed=1)
        frame = alpha.step(*east())                       # alpha owns every UAV now
        bravo.latest = frame
        with pytest.raises(GatewayError, match="owner_conflict") as refused:
            bravo.step(*east())
        assert "'alpha'" in refused.value.reason
        frame = alpha.step(*east())                       # alpha flies on, and is told
        conflict, = events_of(frame, EventKind.OWNER_CONFLICT)
        assert (conflict["agent"], conflict["owner"]) == ("bravo", "alpha")
        assert conflict["uavs"] == list(alpha.info.engine.agents)
        assert not events_of(frame, EventKind.REFUSED_COMMAND)
        assert alpha.info.lease_s == 1.0 and not alpha.info.shared_control
        # alpha goes silent: after the lease (here the 30 s timeout holds the tick), bravo
        # may command; it is refused until then
        bravo.latest, held_at = frame, frame.tick
        deadline = time.monotonic() + DEADLINE_S
        while time.monotonic() < deadline:
            try:
                frame = bravo.step(*east())
                break
            except GatewayError as exc:
                assert exc.code == "owner_conflict"
                bravo.latest = frame
        assert frame.tick == held_at + 1  # nothing stepped while bravo was refused
        assert (frame.applied_source == 0).all()          # bravo's command flew


def test_shared_control_lets_two_agents_share_uavs(start_server, endpoint: str) -> None:
    start_server(endpoint, "--agents", str(N), "--shared-control", sim=SIM)
    with Client(sim=SIM, connect=endpoint, agent="alpha") as alpha, \
            Client(sim=SIM, connect=endpoint, agent="bravo", session=alpha.session) as bravo:
        assert alpha.info.shared_control
        alpha.reset(seed=1)
        frame = alpha.step(*east())
        bravo.latest = frame
        frame = bravo.step(*east())
        assert frame.tick == 2 and not events_of(frame, EventKind.OWNER_CONFLICT)


def test_both_agent_processes_say_so(start_server, endpoint: str, procs: list[Proc]) -> None:
    start_server(endpoint, "--agents", str(N), sim=SIM)
    procs.append(alpha := Proc("-m", "apps.agent", "--sim", SIM, "--connect", endpoint,
                               "--agent", "alpha"))
    alpha.wait_line("flying")
    procs.append(bravo := Proc("-m", "apps.agent", "--sim", SIM, "--connect", endpoint,
                               "--agent", "bravo", "--max-refusals", "5"))
    assert bravo.popen.wait(timeout=DEADLINE_S) == 1
    while bravo.line(1.0) is not None:
        pass
    assert any("owner_conflict" in line and "'alpha'" in line for line in bravo.seen), bravo.seen
    warned = alpha.wait_line("tried to command our UAVs")
    assert "'bravo'" in warned
    assert alpha.popen.poll() is None                     # alpha flies on


def test_replies_are_bounded_whatever_is_sent(start_server, endpoint: str) -> None:
    start_server(endpoint, "--agents", str(N), "--command-timeout", "30", sim=SIM)
    with Client(sim=SIM, connect=endpoint, agent="flood") as client:
        frame = client.reset(seed=1)
        publisher = client._commands
        lacking = encode("command", {"sim": SIM, "agent": "flood", "tick": 0,
                                     "uavs": ["u" * 2000]})  # under the cap, no arrays
        errors: list[dict] = []
        deadline = time.monotonic() + DEADLINE_S

        def settle(count: int) -> None:
            """Wait for ``count`` refusals in all (sent in batches under the server's bound
            of 32 waiting commands per sender, so none is shed)."""
            while len(errors) < count and time.monotonic() < deadline:
                errors.extend(e for e in client.errors() if e["agent"] == "flood")

        publisher.put(b"x" * 10_000_000)
        for batch in range(10):
            for _ in range(20):
                publisher.put(lacking)
            settle(1 + 20 * (batch + 1))
        publisher.put(Command("flood", 0, ("uav_0",), np.full((1, 1), 99.0),
                              np.ones((1, 1, 3))).to_bytes(SIM))
        settle(202)
        assert errors[0]["code"] == "too_large"
        assert all(len(e["reason"]) <= MAX_REASON_CHARS for e in errors)
        assert {e["code"] for e in errors} == {"too_large", "malformed", "bad_value"}
        frame = client.step(*east())
        gateway = [e for e in frame.state.events if e["world"] == -1]
        dropped, = events_of(frame, EventKind.EVENTS_DROPPED)
        assert len(gateway) == client.info.limits.max_gateway_events + 1
        assert dropped["count"] == 202 - client.info.limits.max_gateway_events
        assert sum(dropped["kinds"].values()) == dropped["count"]


def test_assigned_uavs_are_refused_to_other_agents_and_each_sends_its_own(
        start_server, endpoint: str) -> None:
    start_server(endpoint, "--agents", str(N), "--assign", "alpha=uav_0,uav_1",
                 "--assign", "bravo=uav_2", "--command-timeout", "30", sim=SIM)
    with Client(sim=SIM, connect=endpoint, agent="alpha") as alpha, \
            Client(sim=SIM, connect=endpoint, agent="bravo", session=alpha.session) as bravo:
        frame = alpha.reset(seed=1)
        assert alpha.info.assignment == {"alpha": ("uav_0", "uav_1"), "bravo": ("uav_2",)}
        bravo.latest = frame
        with pytest.raises(GatewayError, match="not_assigned") as refused:
            bravo.step(*east(), uavs=alpha.info.engine.agents)   # alpha's UAVs too: refused
        assert "uav_0" in refused.value.reason and "uav_2" not in refused.value.reason
        alpha.send(*east())                 # every column given; alpha sends uav_0, uav_1
        frame = bravo.step(*east())         # bravo sends uav_2: the tick is complete
        assert frame.tick == 1 and (frame.applied_source == 0).all()
        refusals = events_of(frame, EventKind.REFUSED_COMMAND)
        assert [(e["agent"], e["code"]) for e in refusals] == [("bravo", "not_assigned")]
