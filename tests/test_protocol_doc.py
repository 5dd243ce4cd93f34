"""A "foreign client" written from docs/protocol.md alone, against a real server process.

The client part uses only ``zenoh``, ``msgpack`` and ``numpy`` (no ``acs_bridge``, no
``sim_server``; its encoding and geodesy helpers are :mod:`study.doc_client`, which imports
nothing else either): if this test passes, the document is enough to write a client. Section
numbers in the comments refer to docs/protocol.md. Every wait is a queue read with a
deadline.
"""

from __future__ import annotations

import queue
import time
from collections.abc import Callable
from typing import Any

import msgpack
import numpy as np
import pytest
import zenoh

from study import doc_client
from study.doc_client import VERSION, WIRE_DTYPES, pack, unpack

SIM = "doc"
AGENT = "doc_agent"
K = 2  # worlds
N = 3  # UAVs
WAIT_S = 20.0

# -- sections 1, 3 and 5: the document's client (zenoh, msgpack, numpy only) -------------


def command(tick: int, velocity: np.ndarray, direction: np.ndarray,
            uavs: list[str]) -> bytes:
    """A command message of this test's agent (section 4.4)."""
    return doc_client.command(SIM, AGENT, tick, uavs, velocity, direction)


def query(session: zenoh.Session, key: str, payload: bytes | None = None) -> tuple[bool, bytes]:
    """One query; returns (ok, payload) of its single reply."""
    ok, reply, _ = doc_client.query(session, key, payload, WAIT_S)
    return ok, reply


def take(q: queue.Queue, kind: str, accept: Callable[[dict], bool],
         raw: dict[int, bytes] | None = None) -> dict[str, Any]:
    """The first message on ``q`` that ``accept`` takes, skipping others, with a deadline;
    frames' bytes are kept in ``raw`` by ``seq`` (section 4.3)."""
    deadline = time.monotonic() + WAIT_S
    while True:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            pytest.fail(f"no matching {kind} message within {WAIT_S}s")
        try:
            payload = q.get(timeout=remaining)
        except queue.Empty:
            continue
        message = unpack(payload, kind)
        if raw is not None:
            raw[message["seq"]] = payload
        if accept(message):
            return message


# -- checks of one frame against sections 4.3 and 5 -----------------------------------------

def check_frame_layout(frame: dict[str, Any], info: dict[str, Any]) -> None:
    k, n = info["n_worlds"], len(info["agents"])
    r, t, d = info["n_radars"], info["n_targets"], info["observation"]["size"]
    expected = {
        ("obs",): ("float32", (k, n, d)), ("reward",): ("float32", (k, n)),
        ("terminated",): ("bool", (k,)), ("truncated",): ("bool", (k,)),
        ("episode",): ("int32", (k,)), ("episode_step",): ("int32", (k,)),
        ("reset",): ("bool", (k,)),
        ("uav", "enu"): ("float64", (k, n, 3)), ("uav", "lla"): ("float64", (k, n, 3)),
        ("uav", "ecef"): ("float64", (k, n, 3)), ("uav", "vel_enu"): ("float32", (k, n, 3)),
        ("uav", "status"): ("uint8", (k, n)),
        ("radar", "enu"): ("float64", (k, r, 3)), ("radar", "range_m"): ("float32", (k, r)),
        ("target", "enu"): ("float64", (k, t, 3)), ("target", "found"): ("bool", (k, t)),
    }
    for path, (dtype, shape) in expected.items():
        value = frame
        for key in path:
            value = value[key]
        assert value.dtype == np.dtype(WIRE_DTYPES[dtype]), path
        assert value.shape == shape, path
    assert frame["sim"] == SIM and frame["run"] == info["run"]
    assert isinstance(frame["seq"], int) and frame["seq"] >= 0
    assert isinstance(frame["events"], list)


def check_geodesy(frame: dict[str, Any], info: dict[str, Any]) -> None:
    for entity in ("uav", "radar", "target"):
        state = frame[entity]
        np.testing.assert_allclose(doc_client.enu_to_ecef(info["origin"], state["enu"]),
                                   state["ecef"], rtol=0, atol=1e-3)
        np.testing.assert_allclose(doc_client.lla_to_ecef(state["lla"]), state["ecef"], rtol=0,
                                   atol=1e-3)
    altitude = info["details"]["flight_altitude_m"]
    assert np.all(frame["uav"]["enu"][..., 2] == altitude)
    assert np.all(frame["radar"]["enu"][..., 2] == 0)
    assert np.all(frame["target"]["enu"][..., 2] == 0)


def check_observation(frame: dict[str, Any], info: dict[str, Any]) -> None:
    """The built-in layout of docs/scenarios.md, read through info.observation."""
    fields = info["observation"]["fields"]
    assert sum(f["size"] for f in fields) == info["observation"]["size"]
    offsets = np.cumsum([0] + [f["size"] for f in fields])
    part = {f["name"]: frame["obs"][..., offsets[i]:offsets[i + 1]] for i, f in enumerate(fields)}
    v_max = info["action"]["velocity"]["max"]
    xy = frame["uav"]["enu"][..., :2]
    np.testing.assert_allclose(part["self_vel"], frame["uav"]["vel_enu"][..., :2] / v_max,
                               atol=1e-6)
    np.testing.assert_allclose(part["self_pos"], xy / 1000.0, atol=1e-5)
    targets = frame["target"]["enu"][..., :2]
    rel = (targets[:, None, :, :] - xy[:, :, None, :]).reshape(*xy.shape[:2], -1)
    np.testing.assert_allclose(part["target_rel"], rel / 1000.0, atol=1e-5)
    np.testing.assert_array_equal(part["target_found"],
                                  np.broadcast_to(frame["target"]["found"][:, None, :],
                                                  part["target_found"].shape))


# -- the test ---------------------------------------------------------------------------------

def test_foreign_client_follows_the_protocol_document(endpoint, start_server):
    start_server(endpoint, "--scenario", "wargame", "--agents", str(N), "--worlds", str(K),
                 "--command-timeout", "60", sim=SIM)
    frames: queue.Queue[bytes] = queue.Queue()
    errors: queue.Queue[bytes] = queue.Queue()
    alive: queue.Queue[tuple[str, str]] = queue.Queue()
    raw: dict[int, bytes] = {}
    with zenoh.open(doc_client.client_config(endpoint)) as session:
        # Section 10 step 1: declare before asking, callbacks only queue bytes.
        session.declare_subscriber(f"acs/{SIM}/frame", lambda s: frames.put(s.payload.to_bytes()))
        session.declare_subscriber(f"acs/{SIM}/error", lambda s: errors.put(s.payload.to_bytes()))
        session.liveliness().declare_subscriber(
            f"acs/{SIM}/alive/*", lambda s: alive.put((str(s.kind), str(s.key_expr))),
            history=True)
        publisher = session.declare_publisher(f"acs/{SIM}/cmd/{AGENT}",
                                              congestion_control=zenoh.CongestionControl.BLOCK)

        # Section 4.1: info.
        ok, payload = query(session, f"acs/{SIM}/info")
        assert ok
        info = unpack(payload, "info")
        assert info["sim"] == SIM and info["mode"] == "lockstep"
        # Section 2.1: the run id, and the liveliness token that announces it.
        run = info["run"]
        assert isinstance(run, str) and len(run) == 8
        assert alive.get(timeout=WAIT_S) == ("SampleKind.PUT", f"acs/{SIM}/alive/{run}")
        limits = info["limits"]
        assert limits["max_reason_chars"] == 256 and limits["max_gateway_events"] == 64
        assert limits["max_command_bytes"] == 4096 + 32 * K * N + sum(len(u) + 8 for u in
                                                                       info["agents"])
        assert info["history"]["frames"] > 0 and info["shared_control"] is False
        assert info["scenario"] == "wargame"
        assert info["n_worlds"] == K and info["n_radars"] == 4 and info["n_targets"] == N
        uavs = info["agents"]
        assert len(uavs) == N and len(set(uavs)) == N
        v_min, v_max = info["action"]["velocity"]["min"], info["action"]["velocity"]["max"]
        assert 0 < v_min < v_max and info["action"]["direction"]["frame"] == "ENU"
        dt = info["dt"]

        # Section 4.2 and 8: reset with a seed; frame 0 is the reply.
        reset = pack({"protocol": VERSION, "kind": "reset", "seed": 7})
        ok, first = query(session, f"acs/{SIM}/reset", reset)
        assert ok
        frame = unpack(first, "frame")
        raw[frame["seq"]] = first
        check_frame_layout(frame, info)
        assert frame["tick"] == 0 and frame["time_s"] == 0.0
        assert frame["applied"] is None and frame["events"] == []
        assert frame["reset"].all() and not frame["terminated"].any()
        assert (frame["episode"] == 0).all() and (frame["episode_step"] == 0).all()
        assert (frame["reward"] == 0).all() and (frame["uav"]["status"] == 0).all()
        check_geodesy(frame, info)
        check_observation(frame, info)
        # Section 7: the same seed gives the same bytes.
        ok, again = query(session, f"acs/{SIM}/reset", reset)
        assert ok and unpack(again, "frame")["seq"] == frame["seq"] + 1
        frame = unpack(again, "frame")
        raw[frame["seq"]] = again
        strip = {"seq"}  # section 4.3: a new frame number, the same content
        assert {k: v for k, v in msgpack.unpackb(again).items() if k not in strip} == \
            {k: v for k, v in msgpack.unpackb(first).items() if k not in strip}

        # Section 6.2: lockstep, a command for the tick of the latest frame.
        rng = np.random.default_rng(0)
        speed = frame["uav"]["vel_enu"][..., :2]
        speed = np.hypot(speed[..., 0], speed[..., 1])
        accel = info["details"]["accel_max"] * dt
        for tick in range(3):
            velocity = rng.uniform(v_min, v_max, size=(K, N)).astype(np.float32)
            direction = rng.normal(size=(K, N, 3)).astype(np.float32)
            seq = frame["seq"]
            publisher.put(command(tick, velocity, direction, uavs))
            frame = take(frames, "frame", lambda f, t=tick: f["tick"] >= t + 1, raw)
            assert frame["tick"] == tick + 1 and frame["seq"] == seq + 1
            assert frame["time_s"] == pytest.approx((tick + 1) * dt)
            check_frame_layout(frame, info)
            check_geodesy(frame, info)
            check_observation(frame, info)
            applied = frame["applied"]
            np.testing.assert_array_equal(applied["velocity"], velocity)
            horizontal = direction.astype(np.float64)
            horizontal[..., 2] = 0
            horizontal /= np.linalg.norm(horizontal, axis=-1, keepdims=True)
            np.testing.assert_allclose(applied["direction"], horizontal, atol=1e-6)
            assert (applied["source"] == 0).all()
            assert (frame["episode_step"] == tick + 1).all() and not frame["reset"].any()
            new_speed = np.hypot(*np.moveaxis(frame["uav"]["vel_enu"][..., :2], -1, 0))
            assert np.all(np.abs(new_speed - speed) <= accel + 1e-4)
            assert np.all((new_speed >= v_min - 1e-4) & (new_speed <= v_max + 1e-4))
            speed = new_speed
        server_tick = frame["tick"]

        # Section 8.1: the history holds the frames just published, byte for byte.
        last = frame["seq"]
        ok, payload = query(session, f"acs/{SIM}/history?from={last - 2};to={last}")
        history = unpack(payload, "history")
        assert ok and history["run"] == run and history["next"] is None
        assert history["first"] <= last - 2 and history["last"] == last
        assert history["frames"] == [raw[s] for s in range(last - 2, last + 1)]

        # Section 9: a malformed message and one of another version are refused.
        publisher.put(b"\x93\x01\x02")
        error = take(errors, "error", lambda e: True)
        assert error["code"] == "malformed" and error["agent"] == AGENT
        assert error["tick"] == server_tick and error["sim"] == SIM
        assert isinstance(error["reason"], str)
        publisher.put(pack({"protocol": 1, "kind": "command", "sim": SIM, "agent": AGENT,
                            "tick": server_tick}))
        error = take(errors, "error", lambda e: True)
        assert error["code"] == "version" and error["agent"] == AGENT
        assert error["tick"] == server_tick

        # Section 9.1: a payload over its cap is refused unread, with a short reason.
        publisher.put(pack({"protocol": "x" * limits["max_command_bytes"], "kind": "command"}))
        error = take(errors, "error", lambda e: True)
        assert error["code"] == "too_large" and error["agent"] == AGENT
        assert len(error["reason"]) <= limits["max_reason_chars"]

        # The world did not move: latest is still the same tick.
        ok, payload = query(session, f"acs/{SIM}/latest")
        assert ok and unpack(payload, "frame")["tick"] == server_tick

        # Section 8: a refused reset comes back as a reply-error carrying an error message.
        ok, payload = query(session, f"acs/{SIM}/reset",
                            pack({"protocol": VERSION, "kind": "reset", "seed": -1}))
        assert not ok
        error = unpack(payload, "error")
        assert error["code"] == "bad_value" and error["agent"] is None and error["tick"] is None
        take(errors, "error", lambda e: e["code"] == "bad_value")

        # Section 4.6: the refusals are events of the next frame.
        velocity = np.full((K, N), v_max, np.float32)
        direction = np.tile(np.array([0.0, 1.0, 0.0], np.float32), (K, N, 1))
        publisher.put(command(server_tick, velocity, direction, uavs))
        # Section 6.5: the UAVs are ours now; another agent's command for them is refused.
        rival = session.declare_publisher(f"acs/{SIM}/cmd/rival",
                                          congestion_control=zenoh.CongestionControl.BLOCK)
        rival.put(pack({**msgpack.unpackb(command(server_tick + 1, velocity, direction, uavs)),
                        "agent": "rival"}))
        frame = take(frames, "frame", lambda f: f["tick"] > server_tick)
        assert frame["tick"] == server_tick + 1
        refused = [e for e in frame["events"] if e["kind"] in ("refused_command",
                                                                "refused_reset")]
        assert [(e["kind"], e["code"]) for e in refused] == [
            ("refused_command", "malformed"), ("refused_command", "version"),
            ("refused_command", "too_large"), ("refused_reset", "bad_value")]
        assert all(e["world"] == -1 for e in refused)
        assert [e["agent"] for e in refused] == [AGENT, AGENT, AGENT, None]
        error = take(errors, "error", lambda e: True)
        assert (error["code"], error["agent"]) == ("owner_conflict", "rival")
        assert error["command_tick"] == server_tick + 1 and AGENT in error["reason"]
        publisher.put(command(server_tick + 1, velocity, direction, uavs))
        frame = take(frames, "frame", lambda f: f["tick"] > server_tick + 1)
        conflicts = [e for e in frame["events"] if e["kind"] == "owner_conflict"]
        assert conflicts == [{"world": -1, "kind": "owner_conflict", "agent": "rival",
                              "owner": AGENT, "uavs": uavs, "tick": server_tick + 1}]
        assert errors.empty()
