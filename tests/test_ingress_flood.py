"""A sender flooding its own command key is shed before its commands queue, so another agent
keeps flying; refusals of commands an agent did not send (junk, 10 MB payloads on its key from
another process) are never counted against it. Real server, real agents, real floods from
processes of their own."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
from support import DEADLINE_S, Proc, free_port, scrape

from acs_bridge.client import Client

FLOOD = """
import sys, time
from acs_bridge.session import open_client
connect, key, size, seconds = sys.argv[1], sys.argv[2], int(sys.argv[3]), float(sys.argv[4])
session = open_client(connect, 10.0)
publisher = session.declare_publisher(key)
payload = b"\\x81" * size        # junk (a map of one entry, cut short): refused unread
end = time.monotonic() + seconds
puts = 0
while time.monotonic() < end:
    publisher.put(payload)
    puts += 1
print(puts, flush=True)
session.close()
"""
"""Publishes ``size`` bytes of junk on ``key`` as fast as it can for ``seconds``."""


def flooder(endpoint: str, key: str, size: int, seconds: float) -> subprocess.Popen:
    """A process flooding ``key`` (it prints its count of puts at the end)."""
    return subprocess.Popen([sys.executable, "-c", FLOOD, endpoint, key, str(size),
                             str(seconds)], stdout=subprocess.PIPE, text=True)


def test_a_sender_flooding_its_key_is_shed_and_another_agent_keeps_flying(
        endpoint: str, start_server) -> None:
    port = free_port()
    start_server(endpoint, "--scenario", "wargame", "--agents", "3", "--metrics", str(port),
                 sim="flood")
    velocity, direction = np.full((1, 3), 20.0), np.tile([1.0, 0.0, 0.0], (1, 3, 1))
    with Client(sim="flood", connect=endpoint, agent="alpha") as alpha:
        alpha.fetch_latest()
        flood = flooder(endpoint, "acs/flood/cmd/bravo", 64, 8.0)
        steps = 0
        while flood.poll() is None:              # alpha flies all through the flood
            alpha.step(velocity, direction)
            steps += 1
        puts = int(flood.communicate(timeout=DEADLINE_S)[0])
        for _ in range(20):
            alpha.step(velocity, direction)      # and after it, with nothing in the way
    samples = scrape(port)
    shed = samples["acs_server_commands_shed_total"]
    refused = samples['acs_server_refused_total{code="malformed"}']
    assert steps > 0 and shed > 0, (steps, puts, samples)
    assert shed + refused <= puts       # every junk command was either shed or refused


def test_refusals_of_another_process_on_an_agents_key_are_not_counted_against_it(
        endpoint: str, start_server, procs) -> None:
    start_server(endpoint, "--scenario", "wargame", "--agents", "3", sim="junk")
    agent = Proc("-m", "apps.agent", "--sim", "junk", "--connect", endpoint, "--agent", "alpha",
                 "--max-refusals", "3")
    procs.append(agent)
    agent.wait_line("flying")
    flood = flooder(endpoint, "acs/junk/cmd/alpha", 10_000_000, 4.0)
    flood.communicate(timeout=DEADLINE_S)
    warned = agent.wait_line("another process publishes on this agent's key")
    assert "too_large" in warned and "not counted against it" in warned
    assert agent.popen.poll() is None, agent.seen       # still flying after the flood
    agent.stop()
    assert agent.popen.returncode == 0, agent.seen
