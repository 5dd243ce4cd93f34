"""Every kind of bad input is refused with its reason; the world is unchanged; the server lives."""

import queue

import msgpack
import numpy as np
import pytest

from acs_bridge import keys
from acs_bridge.client import Client, GatewayError
from acs_bridge.messages import error_from_bytes
from acs_bridge.schema import PROTOCOL_VERSION, encode

SIM = "bad"
UAVS = ["uav_0", "uav_1", "uav_2"]


def command(tick: int = 0, uavs: list[str] = UAVS, velocity: object = None,
            direction: object = None, **extra: object) -> bytes:
    k, m = 1, len(uavs)
    body = {"sim": SIM, "agent": "rogue", "tick": tick, "uavs": uavs,
            "velocity": np.full((k, m), 20.0, np.float32) if velocity is None else velocity,
            "direction": np.tile(np.float32([1, 0, 0]), (k, m, 1)) if direction is None
            else direction, **extra}
    return encode("command", body)


def raw(message: dict) -> bytes:
    return msgpack.packb(message, use_bin_type=True)


BAD = {
    "garbage": (b"\x93\x01", "malformed"),
    "not a map": (raw([1, 2]), "malformed"),
    "wrong version": (raw({"protocol": PROTOCOL_VERSION + 1, "kind": "command"}), "version"),
    "no version": (raw({"kind": "command"}), "version"),
    "wrong kind": (encode("info", {}), "bad_kind"),
    "missing field": (encode("command", {"sim": SIM, "agent": "rogue", "tick": 0}), "malformed"),
    "unknown uav": (command(uavs=["uav_0", "uav_9", "uav_2"]), "unknown_uav"),
    "duplicate uav": (command(uavs=["uav_0", "uav_0"]), "malformed"),
    "stale tick": (command(tick=-1), "stale_tick"),
    "future tick": (command(tick=5), "future_tick"),
    "nan velocity": (command(velocity=np.float32([[np.nan, 20, 20]])), "bad_value"),
    "inf direction": (command(direction=np.float32([[[np.inf, 0, 0]] * 3])), "bad_value"),
    "too fast": (command(velocity=np.float32([[20, 99, 20]])), "bad_value"),
    "too slow": (command(velocity=np.float32([[20, 20, 1]])), "bad_value"),
    "vertical only": (command(direction=np.float32([[[0, 0, 1]] * 3])), "bad_value"),
    "wrong shape": (command(velocity=np.float32([[20, 20]])), "bad_shape"),
    "wrong dtype": (command(velocity=np.array([[1, 2, 3]], np.int32)), "bad_dtype"),
    "list not blob": (command(velocity=[[20.0, 20.0, 20.0]]), "malformed"),
}


@pytest.fixture
def server(start_server, endpoint: str) -> str:
    start_server(endpoint, "--scenario", "wargame", "--agents", "3", sim=SIM)
    return endpoint


def test_every_bad_command_is_refused_and_changes_nothing(server: str) -> None:
    with Client(sim=SIM, connect=server, agent="probe") as client:
        before = client.reset(seed=5)
        errors: queue.SimpleQueue = queue.SimpleQueue()
        sub = client.session.declare_subscriber(keys.error(SIM),
                                                lambda s: errors.put(s.payload.to_bytes()))
        rogue = client.session.declare_publisher(keys.command(SIM, "rogue"))
        for name, (payload, code) in BAD.items():
            rogue.put(payload)
            error = error_from_bytes(errors.get(timeout=10))
            assert error["code"] == code, (name, error)
            assert error["reason"] and error["sim"] == SIM
        sub.undeclare()
        rogue.undeclare()
        after = client.fetch_latest()
        assert after.tick == before.tick == 0
        for group in ("uav", "radar", "target"):
            for key, value in before.state.uav.items() if group == "uav" else \
                    getattr(before.state, group).items():
                np.testing.assert_array_equal(getattr(after.state, group)[key], value)
        # the server is alive and steps normally; the refusals are reported in the next frame
        frame = client.step(np.full((1, 3), 20.0), np.tile([0.0, 1.0, 0.0], (1, 3, 1)))
        assert frame.tick == 1
        refused = [e for e in frame.state.events if e["kind"] == "refused_command"]
        assert len(refused) == len(BAD)


def test_client_raises_on_its_own_refused_command(server: str) -> None:
    with Client(sim=SIM, connect=server, agent="me") as client:
        client.reset(seed=1)
        with pytest.raises(GatewayError, match="bad_value"):
            client.step(np.full((1, 3), 500.0), np.ones((1, 3, 3)))
        assert client.fetch_latest().tick == 0


def test_bad_reset_request_is_refused(server: str) -> None:
    with Client(sim=SIM, connect=server, agent="me") as client:
        for payload in (encode("reset", {"seed": -4}), encode("reset", {"seed": "x"}),
                        b"\xc1", encode("command", {})):
            with pytest.raises(GatewayError):
                client._query(keys.reset(SIM), payload)
        assert client.reset(seed=2).tick == 0

