"""Lockstep timeouts hold the last command; real-time mode steps on its own clock."""

import numpy as np

from acs_bridge.client import Client
from acs_bridge.messages import COMMAND_SOURCES

EAST = np.tile([1.0, 0.0, 0.0], (1, 3, 1))


def test_lockstep_holds_missing_uavs_after_the_timeout(start_server, endpoint: str) -> None:
    start_server(endpoint, "--agents", "3", "--command-timeout", "0.3", sim="lt")
    with Client(sim="lt", connect=endpoint, agent="partial") as client:
        client.reset(seed=4)
        first = client.step(np.full((1, 3), 30.0), EAST)  # everyone answers: no timeout
        assert first.tick == 1 and "command_timeout" not in [e["kind"] for e in
                                                             first.state.events]
        # now only uav_0 answers; uav_1 and uav_2 must hold their last command (30 m/s east)
        second = client.step(np.full((1, 1), 12.0), EAST[:, :1], uavs=["uav_0"])
        assert second.tick == 2
        timeout = [e for e in second.state.events if e["kind"] == "command_timeout"]
        assert timeout == [{"world": -1, "kind": "command_timeout", "uavs": ["uav_1", "uav_2"],
                            "tick": 1}]
        assert second.applied_source[0].tolist() == [COMMAND_SOURCES["command"],
                                                     COMMAND_SOURCES["held"],
                                                     COMMAND_SOURCES["held"]]
        np.testing.assert_allclose(second.applied_velocity[0], [12.0, 30.0, 30.0])


def test_lockstep_keeps_stepping_with_held_commands_once_an_agent_went_silent(
        start_server, endpoint: str) -> None:
    start_server(endpoint, "--agents", "3", "--command-timeout", "0.2", sim="ls")
    with Client(sim="ls", connect=endpoint, agent="quitter") as client:
        client.reset(seed=4)
        client.step(np.full((1, 3), 30.0), EAST)
        later = client.wait_frame(4)  # no more commands: the server holds and goes on
        assert later.tick >= 4 and set(later.applied_source[0]) == {COMMAND_SOURCES["held"]}


def test_realtime_steps_without_commands_and_applies_the_latest(start_server,
                                                                 endpoint: str) -> None:
    start_server(endpoint, "--agents", "3", "--mode", "realtime", "--rate", "50", sim="rt")
    with Client(sim="rt", connect=endpoint, agent="rt") as client:
        assert client.info.mode == "realtime"
        start = client.fetch_latest()
        later = client.wait_frame(start.tick + 5)  # it ticks by itself
        client.send(np.full((1, 3), 13.0), EAST, tick=later.tick)
        deadline_tick = later.tick + 10
        while True:
            frame = client.wait_frame(client.latest.tick + 1)
            if frame.applied_source is not None and \
                    (frame.applied_source[0] == COMMAND_SOURCES["command"]).all():
                np.testing.assert_allclose(frame.applied_velocity[0], 13.0)
                break
            assert frame.tick < deadline_tick, "the command was never applied"
