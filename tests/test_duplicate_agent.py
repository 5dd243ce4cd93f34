"""One process per agent id: a second ``acs-agent`` with a name already flying exits 2 at
once, naming the id, and the server reports ``duplicate_agent`` while the first flies on."""

from __future__ import annotations

import threading
import time

import pytest
import zenoh
from support import DEADLINE_S, Proc

from acs_bridge import keys
from acs_bridge.agent_claim import ClaimBook, DuplicateAgentError, claim_agent, session_id
from acs_bridge.client import Client
from acs_bridge.events import EventKind
from acs_bridge.schema import decode

SIM = "dup"


def lines_of(child) -> list[str]:
    """Every line the child has printed so far."""
    while child.line(0.2) is not None:
        pass
    return child.seen


def test_the_claim_book_reports_a_second_session_once() -> None:
    book = ClaimBook()
    key = "acs/dup/agent/alpha/{}".format
    assert book.update(key("s1"), True) is None
    assert book.update(key("s1"), True) is None               # the same session again
    assert book.update(key("s2"), True) == ["s1", "s2"]
    assert book.update(key("s2"), False) is None
    assert book.update("acs/dup/agent/bravo/s3", True) is None  # another id is no rival
    assert book.holders == {"alpha": ["s1"], "bravo": ["s3"]}
    book.update(key("s1"), False)
    assert book.update(key("s4"), True) is None               # alpha was given back


@pytest.mark.e2e
def test_a_second_agent_with_the_same_name_exits_2_and_the_first_flies_on(
        start_server, endpoint: str, procs) -> None:
    start_server(endpoint, "--agents", "3", sim=SIM)
    connect = ["--sim", SIM, "--connect", endpoint, "--idle-timeout", "60"]
    first = Proc("-m", "apps.agent", *connect, "--agent", "alpha")
    procs.append(first)
    with Client(sim=SIM, connect=endpoint, commands=False, observer=True) as watcher:
        told: list[dict] = []
        errors_sub = watcher.session.declare_subscriber(
            keys.error(SIM), lambda s: told.append(decode(s.payload.to_bytes())))
        flying = watcher.next_frame(timeout_s=DEADLINE_S)
        assert flying is not None, "the first agent does not fly"
        second = Proc("-m", "apps.agent", *connect, "--agent", "alpha")
        procs.append(second)
        assert second.popen.wait(timeout=DEADLINE_S) == 2
        said = "".join(lines_of(second))
        assert "already flies as agent 'alpha'" in said and "--agent NAME" in said, said
        assert "flying" not in said, said
        # the server told everyone, and the first agent was not refused for it
        seen, deadline = [], time.monotonic() + DEADLINE_S
        while not seen and time.monotonic() < deadline:
            frame = watcher.next_frame(timeout_s=1.0)
            if frame is not None:
                seen += [e for e in frame.state.events
                         if e["kind"] == EventKind.DUPLICATE_AGENT]
        assert seen and seen[0]["agent"] == "alpha" and len(seen[0]["sessions"]) == 2, seen
        errors = [e for e in told if e.get("code") == "duplicate_agent"]
        assert errors and errors[0]["agent"] == "alpha", told
        errors_sub.undeclare()
        ticks = [watcher.next_frame(timeout_s=DEADLINE_S) for _ in range(20)]
        assert all(t is not None for t in ticks), "the first agent stopped flying"
        assert first.popen.poll() is None, lines_of(first)
        assert not [line for line in lines_of(first) if "refused" in line], first.seen


@pytest.mark.e2e
def test_claim_agent_refuses_an_id_held_by_another_session(start_server,
                                                          endpoint: str) -> None:
    start_server(endpoint, sim=SIM)
    with Client(sim=SIM, connect=endpoint, agent="a") as one, \
            Client(sim=SIM, connect=endpoint, agent="b") as two:
        seen, gone = threading.Event(), threading.Event()
        held_key = keys.agent_claim(SIM, "alpha", session_id(one.session))
        watch = two.session.liveliness().declare_subscriber(
            keys.agent_claims(SIM, "alpha"),
            lambda s: (seen if s.kind == zenoh.SampleKind.PUT else gone).set()
            if str(s.key_expr) == held_key else None, history=True)
        held = claim_agent(one.session, SIM, "alpha")
        try:
            # a token reaches another session through the router a moment later: a claim
            # made before it arrived could not see it (the server still reports both)
            assert seen.wait(DEADLINE_S), "the held token never reached the other session"
            with pytest.raises(DuplicateAgentError, match="'alpha'"):
                claim_agent(two.session, SIM, "alpha")
            claim_agent(two.session, SIM, "bravo").close()     # another id is free
        finally:
            held.close()
        assert gone.wait(DEADLINE_S), "the id was never given back"
        watch.undeclare()
        claim_agent(two.session, SIM, "alpha").close()         # given back: free again
