"""DIS output: ``acs-dis`` against a real server over Zenoh, read back by opendis's parser.

The receiver here decodes every datagram with ``opendis.PduFactory.createPdu`` (an
independent decoder: it shares nothing with our builder but the library's field layout) and
compares each Entity State PDU with the frames the server sent: ECEF to a millimetre, ids
stable across ticks and episodes, N + R + T PDUs per tick, one batch per tick. Plus unit
tests of the builder, the orientation and the sender.
"""

from __future__ import annotations

import os
import signal
import socket
import threading
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from support import DEADLINE_S, Proc

from acs_bridge import keys
from acs_bridge.client import Client
from acs_bridge.geodesy import LocalFrame
from acs_bridge.local import LocalBackend
from acs_bridge.messages import Frame
from sim_server.config import load_scenario
from sim_server.engine import AcsEngine

createPdu = pytest.importorskip(  # noqa: N816 - opendis's name
    "opendis.PduFactory", reason="opendis is not installed (pip install --no-deps "
    "opendis==1.0, docs/dis.md)").createPdu

# DIS code only after the skip: without opendis the module is skipped before any is imported
from agents.dis import enums  # noqa: E402
from agents.dis.entities import entity_table  # noqa: E402
from agents.dis.kinematics import (  # noqa: E402
    body_axes,
    euler_angles,
    local_axes,
    world_state,
)
from agents.dis.pdu import (  # noqa: E402
    ENTITY_STATE_BYTES,
    EntityStateBuilder,
    dis_timestamp,
    timestamp_seconds,
)
from agents.dis.udp import DisSendError, UdpSender  # noqa: E402

SCENARIO = """
name = "dissmall"
description = "3 UAVs, 2 radars, 2 targets; episodes of 8 steps, so a test sees resets"
[origin]
lat = 40.45
lon = 115.95
alt = 500.0
[area]
size_m = 3000.0
[uav]
count = 3
altitude_m = 1000.0
v_min = 12.0
v_max = 35.0
v_initial = 30.0
accel_max = 3.0
turn_rate_max_deg = 30.0
surveillance_range_m = 100.0
collision_range_m = 20.0
[radar]
count = 2
detection_range_m = 400.0
[target]
count = 2
min_start_distance_m = 400.0
[episode]
max_steps = 8
dt = 1.0
"""


class Receiver:
    """A UDP socket on loopback whose thread decodes every datagram with opendis."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.pdus: list = []
        self.sizes: list[int] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                continue
            self.sizes.append(len(data))
            self.pdus.append(createPdu(data))

    def wait(self, done: Callable[[Receiver], bool], what: str) -> None:
        """Wait until ``done(self)`` holds, with a deadline."""
        deadline = time.monotonic() + DEADLINE_S
        while not done(self):
            assert time.monotonic() < deadline, f"{what}: {len(self.pdus)} PDUs received"
            self._stop.wait(0.05)

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self.sock.close()


@pytest.fixture
def receiver():
    r = Receiver()
    yield r
    r.close()


def dis_args(sim: str, endpoint: str, port: int, *extra: str) -> list[str]:
    return ["-m", "apps.dis", "--sim", sim, "--connect", endpoint, "--port", str(port),
            "--nice", "0", *extra]


def by_tick(pdus: list, dt: float) -> dict[int, list]:
    """PDUs grouped by the tick their timestamp names (simulated time / dt)."""
    out: dict[int, list] = defaultdict(list)
    for pdu in pdus:
        out[round(timestamp_seconds(pdu.timestamp) / dt)].append(pdu)
    return out


def check_tick(pdus: list, frame: Frame, world: int, names: list[str]) -> None:
    """One tick's PDUs against its frame: ids, ECEF, velocity, marking, force."""
    s = frame.state
    ecef = np.concatenate([s.uav["ecef"][world], s.radar["ecef"][world],
                           s.target["ecef"][world]])
    n = s.uav["ecef"].shape[1]
    rotation = LocalFrame(40.45, 115.95, 500.0).rotation
    ids = sorted(p.entityID.entityID for p in pdus)
    assert ids == list(range(1, len(names) + 1)), f"tick {frame.tick}: ids {ids}"
    for pdu in pdus:
        e = pdu.entityID.entityID - 1
        assert (pdu.entityID.siteID, pdu.entityID.applicationID) == (5, 9)
        assert pdu.exerciseID == 3
        assert pdu.marking.charactersString() == names[e]
        loc = pdu.entityLocation
        assert np.abs(np.array([loc.x, loc.y, loc.z]) - ecef[e]).max() <= 1e-3, names[e]
        vel = pdu.entityLinearVelocity
        expected = rotation @ s.uav["vel_enu"][world, e] if e < n else np.zeros(3)
        assert np.allclose([vel.x, vel.y, vel.z], expected, atol=1e-4), names[e]
        assert pdu.forceId == (enums.FORCE_OPPOSING if e < n else enums.FORCE_FRIENDLY)
        assert pdu.deadReckoningParameters.deadReckoningAlgorithm == (
            enums.DR_FPW if e < n else enums.DR_STATIC)


def test_pdus_carry_every_entity_of_every_tick(start_server, endpoint: str, tmp_path: Path,
                                               procs: list[Proc], receiver: Receiver) -> None:
    scenario = tmp_path / "dissmall.toml"
    scenario.write_text(SCENARIO)
    sim, world, steps = "dis1", 1, 30
    start_server(endpoint, "--scenario", str(scenario), "--worlds", "2",
                 "--command-timeout", "60", sim=sim)
    procs.append(dis := Proc(*dis_args(sim, endpoint, receiver.port, "--world", str(world),
                                       "--exercise", "3", "--site", "5", "--application", "9")))
    dis.wait_line("acs-dis: following")
    with Client(sim=sim, connect=endpoint, agent="driver", timeout_s=DEADLINE_S) as driver:
        info = driver.info.engine
        names = [*info.agents, "radar_0", "radar_1", "target_0", "target_1"]
        frames = {(f := driver.fetch_latest()).tick: f}
        velocity = np.full((2, info.n_agents), 20.0)
        direction = np.zeros((2, info.n_agents, 3))
        direction[..., 1] = 1.0
        for i in range(steps):
            direction[:, 0, 0] = np.sin(i / 3.0)  # one UAV turns, so headings change
            frame = driver.step(velocity, direction)
            frames[frame.tick] = frame
            if i == 10:  # junk and a frame of another run: skipped, counted, no crash
                driver.session.put(keys.monitor(sim), b"\x93junk")
                stray = Frame(**{**frame.__dict__, "run": "deadbeef"})
                driver.session.put(keys.monitor(sim), stray.to_bytes())
    last, entities = max(frames), len(names)
    receiver.wait(lambda r: last in by_tick(r.pdus, info.dt)
                  and len(by_tick(r.pdus, info.dt)[last]) == entities, "the last tick's PDUs")
    dis.wait_line("foreign_run")
    os.kill(dis.popen.pid, signal.SIGTERM)
    summary = dis.wait_line("acs-dis: sent")
    assert dis.popen.wait(timeout=DEADLINE_S) == 0, dis.seen
    assert info.n_radars == 2 and info.n_targets == 2
    assert set(receiver.sizes) == {ENTITY_STATE_BYTES}
    assert all(p.length == ENTITY_STATE_BYTES and p.protocolVersion == 7 for p in receiver.pdus)
    ticks = by_tick(receiver.pdus, info.dt)
    first = min(ticks)
    assert set(ticks) == set(range(first, last + 1)), "a tick's PDUs are missing"
    assert first == min(frames) and steps == last - first  # joined at the latest frame
    for tick, pdus in ticks.items():
        assert len(pdus) == entities, f"tick {tick}: {len(pdus)} PDUs"
        check_tick(pdus, frames[tick], world, names)
    resets = [t for t, f in frames.items() if f.state.reset[world] and t > first]
    assert resets, "no episode ended during the test"  # ids held across episodes (above)
    sent = len(ticks) * entities
    assert f"sent {sent} PDUs for {len(ticks)} ticks (ticks {first}..{last})" in summary
    assert "0 frames lost" in summary and "2 messages rejected" in summary, summary


def test_sigint_stops_it_cleanly_and_bad_worlds_are_refused(
        start_server, endpoint: str, procs: list[Proc], receiver: Receiver) -> None:
    sim = "dis2"
    start_server(endpoint, "--scenario", "wargame", "--agents", "2", "--mode", "realtime",
                 "--rate", "20", sim=sim)
    procs.append(dis := Proc(*dis_args(sim, endpoint, receiver.port)))
    dis.wait_line("acs-dis: following")
    receiver.wait(lambda r: len(r.pdus) >= 3 * (2 + 4 + 2), "three ticks of PDUs")
    os.kill(dis.popen.pid, signal.SIGINT)
    summary = dis.wait_line("acs-dis: sent")
    assert dis.popen.wait(timeout=DEADLINE_S) == 0, dis.seen
    assert "PDUs for" in summary
    procs.append(wrong := Proc(*dis_args(sim, endpoint, receiver.port, "--world", "1")))
    assert wrong.popen.wait(timeout=DEADLINE_S) == 2
    assert "--world 1 does not exist" in wrong.wait_line("error")
    procs.append(refused := Proc(*dis_args(sim, endpoint, receiver.port,
                                           "--address", "255.255.255.255")))
    assert refused.popen.wait(timeout=DEADLINE_S) == 1  # a broadcast without --broadcast
    assert "sending a DIS PDU to 255.255.255.255" in refused.wait_line("error")


def test_an_unresolvable_address_is_a_clear_error() -> None:
    proc = Proc("-m", "apps.dis", "--address", "256.0.0.1", "--connect",
                "tcp/127.0.0.1:1", "--nice", "0")
    assert proc.popen.wait(timeout=DEADLINE_S) == 1
    assert "cannot resolve the DIS address '256.0.0.1'" in proc.wait_line("error")


# -- unit tests of the builder --------------------------------------------------------------

def small_frame() -> tuple[LocalBackend, Frame]:
    """A stepped 2-world, 3-UAV wargame frame (3 UAVs, 4 radars, 3 targets)."""
    backend = LocalBackend(AcsEngine(load_scenario("wargame", agents=3), n_worlds=2))
    backend.reset(7)
    return backend, backend.step(np.full((2, 3), 25.0), np.tile([0.6, 0.8, 0.0], (2, 3, 1)))


def test_builder_output_parses_back_field_for_field() -> None:
    backend, frame = small_frame()
    info = backend.info.engine
    table = entity_table(info)
    rotation = LocalFrame(*info.origin).rotation
    s = frame.state
    position, velocity, angles = world_state(
        {"uav": s.uav, "radar": s.radar, "target": s.target}, 1, rotation)
    datagrams = EntityStateBuilder(table, exercise=9, site=11, application=12).build(
        frame.time_s, position, velocity, angles)
    assert len(datagrams) == 3 + 4 + 3 == len(table)
    for entity, data, p, v, a in zip(table, datagrams, position, velocity, angles,
                                     strict=True):
        assert len(data) == ENTITY_STATE_BYTES
        pdu = createPdu(data)
        assert (pdu.pduType, pdu.protocolFamily, pdu.protocolVersion, pdu.exerciseID,
                pdu.length) == (1, 1, 7, 9, ENTITY_STATE_BYTES)
        assert (pdu.entityID.siteID, pdu.entityID.applicationID, pdu.entityID.entityID) == (
            11, 12, entity.number)
        t = pdu.entityType
        assert (t.entityKind, t.domain, t.country, t.category) == tuple(entity.kind)
        assert pdu.marking.characterSet == enums.MARKING_ASCII
        assert pdu.marking.charactersString() == entity.name
        loc = pdu.entityLocation
        assert [loc.x, loc.y, loc.z] == p.tolist()  # float64 on the wire: exact
        vel, ori = pdu.entityLinearVelocity, pdu.entityOrientation
        assert np.allclose([vel.x, vel.y, vel.z], v, rtol=1e-6, atol=1e-6)
        assert np.allclose([ori.psi, ori.theta, ori.phi], a, rtol=0, atol=1e-6)
        assert abs(timestamp_seconds(pdu.timestamp) - frame.time_s) < 1e-5
    assert np.array_equal(position[:3], s.uav["ecef"][1])
    assert np.array_equal(position[3:7], s.radar["ecef"][1])
    assert np.array_equal(position[7:], s.target["ecef"][1])
    assert np.allclose(velocity[:3], s.uav["vel_enu"][1] @ rotation.T)


def test_entity_table_numbers_forces_and_types() -> None:
    backend, _ = small_frame()
    table = entity_table(backend.info.engine)
    assert [e.number for e in table] == list(range(1, 11))
    assert [e.name for e in table][:4] == ["uav_0", "uav_1", "uav_2", "radar_0"]
    assert {e.force for e in table if e.group == "uav"} == {enums.FORCE_OPPOSING}
    assert {e.force for e in table if e.group != "uav"} == {enums.FORCE_FRIENDLY}
    assert table == entity_table(backend.info.engine)  # the same every time


def test_orientation_points_along_the_velocity_and_level() -> None:
    rng = np.random.default_rng(1)
    lla = np.column_stack([rng.uniform(-80, 80, 50), rng.uniform(-180, 180, 50),
                           rng.uniform(0, 3000, 50)])
    north, down = local_axes(lla)
    east = np.cross(down, north)
    heading = rng.uniform(-np.pi, np.pi, (50, 1))
    velocity = 30.0 * (np.cos(heading) * north + np.sin(heading) * east)
    axes = body_axes(euler_angles(velocity, lla))
    assert np.allclose(axes[:, 0], velocity / 30.0, atol=1e-12)   # x forward
    assert np.allclose(axes[:, 2], down, atol=1e-12)              # z down: level, no roll
    assert np.allclose(axes[:, 1], np.cross(down, axes[:, 0]), atol=1e-12)  # y right
    still = body_axes(euler_angles(np.zeros((50, 3)), lla))
    assert np.allclose(still[:, 0], north, atol=1e-12)            # at rest: facing north


def test_timestamps_are_relative_and_wrap_at_the_hour() -> None:
    for t in (0.0, 1.0, 12.5, 3599.0):
        stamp = dis_timestamp(t)
        assert stamp & 1 == 0 and abs(timestamp_seconds(stamp) - t) < 2e-6
    assert dis_timestamp(3600.0 + 5.0) == dis_timestamp(5.0)
    assert dis_timestamp(3599.9999999) < 2**32


def test_bad_ids_and_addresses_are_refused() -> None:
    backend, _ = small_frame()
    table = entity_table(backend.info.engine)
    for kwargs in ({"exercise": 0}, {"exercise": 256}, {"site": 0}, {"application": 65535}):
        with pytest.raises(ValueError, match="must be"):
            EntityStateBuilder(table, **kwargs)
    with pytest.raises(DisSendError, match="cannot resolve"):
        UdpSender("no-such-host.invalid", 3000)
    with pytest.raises(DisSendError, match=r"not 1\.\.65535"):
        UdpSender("127.0.0.1", 0)
    with UdpSender("255.255.255.255", 3000) as sender, pytest.raises(DisSendError,
                                                                      match="failed"):
        sender.send([b"x"])
