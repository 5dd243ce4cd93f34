"""The Rerun visualiser: real server, scripted agent and ``acs-viz`` as separate processes.

The recording is read back and compared with the frames the server sent (collected here on
the lossless ``frame`` key): every entity present, positions equal, events at their ticks.
A stalled (SIGSTOPped) visualiser must not stop the lockstep loop, and a visualiser stopped
with SIGINT must leave a complete recording.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from support import DEADLINE_S, Proc, viz_args

from acs_bridge.client import Client
from acs_bridge.engine import STATUS_ARRIVED, STATUS_COLLIDING, STATUS_DETECTED
from acs_bridge.geodesy import LocalFrame
from acs_bridge.local import LocalBackend
from acs_bridge.messages import Frame, RemoteInfo
from agents.viz import paths
from agents.viz.analytics import write_disabled_config
from agents.viz.batch import TickPlacer
from agents.viz.parts import part_path, recording_parts
from agents.viz.readback import Recording, read_recording
from agents.viz.recorder import Recorder, follow, join
from agents.viz.style import state_of
from sim_server.config import load_scenario
from sim_server.engine import AcsEngine

SCENARIO = """
name = "vizsmall"
description = "a small 4-UAV wargame whose episodes end within 40 steps"
[origin]
lat = 40.45
lon = 115.95
alt = 500.0
[area]
size_m = 3000.0
[uav]
count = 4
altitude_m = 1000.0
v_min = 12.0
v_max = 35.0
v_initial = 30.0
accel_max = 3.0
turn_rate_max_deg = 30.0
surveillance_range_m = 200.0
collision_range_m = 50.0
[radar]
count = 2
detection_range_m = 400.0
[target]
count = 0
min_start_distance_m = 400.0
[episode]
max_steps = 40
dt = 1.0
"""


@pytest.fixture(autouse=True)
def no_rerun_analytics(tmp_path_factory: pytest.TempPathFactory,
                       monkeypatch: pytest.MonkeyPatch) -> None:
    """Every process started here reads a Rerun configuration with analytics disabled."""
    root = tmp_path_factory.mktemp("rerun-config")
    write_disabled_config(root)
    monkeypatch.setenv("XDG_CONFIG_HOME", str(root / "config"))


def logged_up_to(viz: Proc, timeout_s: float = 0.05) -> int:
    """The last tick of the visualiser's latest ``logged ticks a..b`` debug line, or -1."""
    viz.line(timeout_s)
    ends = [int(line.split("..")[1].split(" ")[0]) for line in viz.seen
            if "logged ticks " in line]
    return max(ends, default=-1)


def drain(client: Client, timeout_s: float = 0.5) -> list[Frame]:
    """Every frame queued on the client, until none arrives for ``timeout_s``."""
    frames = []
    while (frame := client.next_frame(timeout_s=timeout_s)) is not None:
        frames.append(frame)
    return frames


def ticks_of(recording: Recording, entity: str, component: str) -> dict[int, object]:
    """Tick -> value of a component of an entity."""
    return recording.entities[f"/{entity}"].at(component)


def check_entities(recording: Recording, n_uavs: int, n_radars: int, n_targets: int) -> None:
    """Every entity the visualiser draws is in the recording."""
    names = [paths.AREA, paths.GROUND, paths.AXES, paths.MAP_AREA, paths.REWARD, paths.MISSION,
             paths.EVENTS, paths.WORLD]
    names += [p(i) for i in range(n_uavs)
              for p in (paths.uav, paths.uav_trail, paths.map_uav, paths.map_uav_trail)]
    names += [p(j) for j in range(n_radars)
              for p in (paths.radar, paths.radar_zone, paths.radar_zone_fill, paths.map_radar)]
    names += [p(k) for k in range(n_targets) for p in (paths.target, paths.map_target)]
    missing = [n for n in names if f"/{n}" not in recording.entities]
    assert not missing, f"missing entities: {missing}"
    assert recording.n_blueprints >= 1, "the default blueprint is not embedded"


def check_positions(recording: Recording, frames: dict[int, Frame], world: int) -> None:
    """Logged UAV positions equal the frames' (3D as float32, ECEF/LLA/map exactly)."""
    n = frames[min(frames)].state.uav["enu"].shape[1]
    for i in range(n):
        points = ticks_of(recording, paths.uav(i), "Points3D:positions")
        ecef = ticks_of(recording, paths.uav(i), "ecef")
        lla = ticks_of(recording, paths.uav(i), "lla")
        geo = ticks_of(recording, paths.map_uav(i), "GeoPoints:positions")
        assert set(points) == set(frames), "a frame is missing from the recording"
        for tick, frame in frames.items():
            truth = frame.state.uav
            assert np.array_equal(np.array(points[tick][0], dtype=np.float32),
                                  truth["enu"][world, i].astype(np.float32))
            assert np.array_equal(np.array(ecef[tick][0]), truth["ecef"][world, i])
            assert np.array_equal(np.array(lla[tick][0]), truth["lla"][world, i])
            assert np.array_equal(np.array(geo[tick][0]), truth["lla"][world, i, :2])
    rewards = ticks_of(recording, paths.REWARD, "Scalars:scalars")
    for tick, frame in frames.items():
        assert np.array_equal(np.array(rewards[tick]), frame.state.reward[world])


def check_events(recording: Recording, frames: dict[int, Frame], world: int) -> None:
    """The events of the chosen world (and gateway events) are logged at their ticks."""
    expected = sorted((tick, e["kind"]) for tick, f in frames.items()
                      for e in f.state.events if e["world"] in (world, -1))
    rows = recording.entities[f"/{paths.EVENTS}"].rows["TextLog:text"]
    logged = sorted((tick, text[0].split(":")[0]) for tick, text in rows
                    if not text[0].startswith("visualiser:"))
    assert logged == expected
    assert "episode_end" in {kind for _, kind in expected}


def test_recording_matches_the_frames_the_server_sent(start_server, endpoint: str,
                                                      tmp_path: Path, procs: list[Proc]) -> None:
    scenario = tmp_path / "vizsmall.toml"
    scenario.write_text(SCENARIO)
    sim, world, save = "viz1", 1, tmp_path / "runs" / "episode.rrd"
    start_server(endpoint, "--scenario", str(scenario), "--worlds", "2",
                 "--command-timeout", "30", sim=sim)
    with Client(sim=sim, connect=endpoint, agent="observer") as observer:
        first = observer.fetch_latest()
        procs.append(viz := Proc(*viz_args(sim, endpoint, save, "--world", str(world),
                                           "--episodes", "1")))
        viz.wait_line("acs-viz: following")
        procs.append(agent := Proc("-m", "apps.agent", "--sim", sim, "--connect", endpoint,
                                   "--max-ticks", "45", "--log-level", "WARNING"))
        assert agent.popen.wait(timeout=DEADLINE_S) == 0
        assert viz.popen.wait(timeout=DEADLINE_S) == 0, viz.seen
        frames = {f.tick: f for f in [first, *drain(observer)]}
    recording = read_recording(save)
    info = observer.info.engine
    check_entities(recording, info.n_agents, info.n_radars, info.n_targets)
    last = max(ticks_of(recording, paths.uav(0), "Points3D:positions"))
    ends = [t for t, f in frames.items() for e in f.state.events
            if e["kind"] == "episode_end" and e["world"] == world]
    assert ends and last >= ends[0], "the visualiser stopped before the episode ended"
    logged = {t: f for t, f in frames.items() if t <= last}
    check_positions(recording, logged, world)
    check_events(recording, logged, world)
    enu_frame = LocalFrame(*info.origin)  # the 3D view's frame is the server's ENU frame
    assert np.allclose(enu_frame.enu_to_ecef(first.state.uav["enu"]), first.state.uav["ecef"],
                       rtol=0, atol=1e-6)
    radar = ticks_of(recording, paths.radar(0), "Points3D:positions")
    assert np.array_equal(np.array(radar[0][0], dtype=np.float32),
                          first.state.radar["enu"][world, 0].astype(np.float32))
    verify = subprocess.run([sys.executable, "-m", "apps.replay", str(save), "--verify"],
                            capture_output=True, text=True, timeout=DEADLINE_S)
    assert verify.returncode == 0, verify.stderr


def test_a_stalled_visualiser_does_not_stop_lockstep(start_server, endpoint: str,
                                                     tmp_path: Path, procs: list[Proc]) -> None:
    sim, save = "viz2", tmp_path / "stalled.rrd"
    # a history with room to spare: the driver steps on while the visualiser catches up, and
    # under load the default 16384 frames were evicted before it asked for them (CI, load 4)
    start_server(endpoint, "--scenario", "wargame", "--agents", "4", "--history-frames",
                 "65536", "--history-mb", "256", sim=sim)
    with Client(sim=sim, connect=endpoint, agent="driver", timeout_s=5.0) as client:
        info = client.info.engine
        velocity = np.full((1, info.n_agents), info.v_min)
        direction = np.zeros((1, info.n_agents, 3))
        direction[..., 0] = 1.0
        frame = client.fetch_latest()
        for _ in range(50):
            frame = client.step(velocity, direction)
        procs.append(viz := Proc(*viz_args(sim, endpoint, save, "--buffer", "256",
                                           "--log-level", "DEBUG")))
        joined = viz.wait_line("acs-viz: following")
        assert f"from tick {frame.tick};" in joined  # joined mid-episode
        os.kill(viz.popen.pid, signal.SIGSTOP)
        deadline = time.monotonic() + DEADLINE_S
        for _ in range(8000):  # ~19 MB of monitor frames: more than any buffer on the way
            frame = client.step(velocity, direction)  # each step raises after 5 s
            assert time.monotonic() < deadline
        stalled_until = frame.tick
        os.kill(viz.popen.pid, signal.SIGCONT)
        while logged_up_to(viz) <= stalled_until:  # it catches up with frames sent after
            frame = client.step(velocity, direction)  # the stall ...
            assert time.monotonic() < deadline, viz.seen
        os.kill(viz.popen.pid, signal.SIGINT)  # ... and Ctrl-C leaves a complete recording
        summary = viz.wait_line("acs-viz: logged")
        assert viz.popen.wait(timeout=DEADLINE_S) == 0
    assert stalled_until == 8050
    dropped = int(summary.split(" dropped while behind")[0].rsplit(" ", 1)[-1])
    assert dropped == 0, summary  # what the stall cost was refilled from the history
    verify = subprocess.run([sys.executable, "-m", "apps.replay", str(save), "--verify"],
                            capture_output=True, text=True, timeout=DEADLINE_S)
    assert verify.returncode == 0, verify.stderr
    recording = read_recording(save)
    uav_ticks = ticks_of(recording, paths.uav(0), "Points3D:positions")
    assert min(uav_ticks) == 50
    assert set(range(50, stalled_until + 1)) <= set(uav_ticks)  # nothing lost in the stall
    assert 50 in ticks_of(recording, paths.radar(0), "Points3D:positions")


def test_the_visualiser_needs_no_engine() -> None:
    code = ("import sys, apps.viz, apps.replay, agents.viz.readback; "
            "sys.exit('sim_server' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code], timeout=DEADLINE_S).returncode == 0


class ListFeed:
    """A frame source over a list of payloads, handed out a few at a time."""

    def __init__(self, payloads: list[bytes], per_poll: int) -> None:
        self.payloads = payloads
        self.per_poll = per_poll

    def latest(self) -> bytes:
        return self.payloads.pop(0)

    def poll(self, max_frames: int) -> list[bytes]:
        n = min(max_frames, self.per_poll)
        out, self.payloads = self.payloads[:n], self.payloads[n:]
        return out


class ListLogger:
    """A :class:`~agents.viz.logger.FrameLogger` that keeps the batches."""

    def __init__(self) -> None:
        self.batches: list = []
        self.started = self.closed = 0

    def start(self, info: object, world: int) -> None:
        self.started += 1

    def log(self, batch: object) -> None:
        self.batches.append(batch)

    def close(self) -> None:
        self.closed += 1


def small_run(tmp_path: Path) -> tuple[list[Frame], RemoteInfo]:
    """61 frames (a reset and 60 steps due east) of the small scenario, and its info."""
    scenario = tmp_path / "vizsmall.toml"
    scenario.write_text(SCENARIO)
    with LocalBackend(AcsEngine(load_scenario(str(scenario)))) as backend:
        frames = [backend.reset(seed=3)]
        velocity = np.full((1, 4), 20.0)
        direction = np.tile([1.0, 0.0, 0.0], (1, 4, 1))
        frames += [backend.step(velocity, direction) for _ in range(60)]
        return frames, backend.info


def test_follow_logs_every_frame_in_batches_and_stops_when_idle(tmp_path: Path) -> None:
    frames, info = small_run(tmp_path)
    logger = ListLogger()
    recorder = Recorder(info, logger, max_batch=16)
    feed = ListFeed([f.to_bytes() for f in frames], per_poll=5)
    assert join(recorder, feed) == 0
    stats = follow(recorder, feed, threading.Event(), window_s=10.0, idle_timeout_s=0.05)
    recorder.close()
    ticks = [int(t) for b in logger.batches for t in b.ticks]
    assert ticks == list(range(61)) and stats.dropped == 0
    assert max(len(b) for b in logger.batches) == 16  # gathered up to max_batch
    assert (logger.started, logger.closed) == (1, 1)
    assert stats.episodes == sum(e["kind"] == "episode_end" for f in frames
                                 for e in f.state.events)
    assert [lay.tick for b in logger.batches for lay in b.layouts] == [
        f.tick for f in frames if f.state.reset[0]]


def test_tick_placer_skips_repeats_counts_gaps_and_survives_restarts() -> None:
    def frame(tick: int, reset: bool = False) -> Frame:
        applied = None if reset else np.zeros((1, 1))
        return Frame("s", tick, tick * 0.5, None, applied, None, None)  # type: ignore[arg-type]

    placer = TickPlacer(dt=0.5)
    assert placer.place(frame(3)) == (3, 1.5, 0)
    assert placer.place(frame(3)) is None
    assert placer.place(frame(6)) == (6, 3.0, 2)
    assert placer.place(frame(0, reset=True)) == (7, 3.5, 0)
    assert placer.place(frame(1)) == (8, 4.0, 0)
    assert placer.dropped == 2


def test_state_colours_show_the_most_pressing_state() -> None:
    status = np.array([0, STATUS_ARRIVED, STATUS_ARRIVED | STATUS_DETECTED,
                       STATUS_DETECTED | STATUS_COLLIDING], dtype=np.uint8)
    _, names = state_of(status)
    assert list(names) == ["searching", "arrived", "detected", "collided"]


def test_enu_frame_reproduces_the_servers_ecef() -> None:
    frame = LocalFrame(40.45, 115.95, 500.0)
    assert np.allclose(frame.origin_ecef, frame.enu_to_ecef(np.zeros(3)))
    enu = np.array([[1234.5, -4321.0, 1000.0], [-5000.0, 5000.0, 0.0]])
    assert np.allclose(frame.ecef_to_enu(frame.enu_to_ecef(enu)), enu, atol=1e-9)
    lla = frame.enu_to_lla(enu)
    assert np.allclose(frame.lla_to_enu(lla), enu, atol=1e-6)


def test_parts_go_on_along_the_same_timeline_each_with_the_static_scene_and_layout(
        tmp_path: Path) -> None:
    frames, info = small_run(tmp_path)
    loggers = [ListLogger()]

    def new_part() -> ListLogger:
        loggers.append(ListLogger())
        return loggers[-1]

    recorder = Recorder(info, loggers[0], max_batch=10, new_part=new_part, part_frames=25)
    for i in range(0, len(frames), 10):
        recorder.ingest(frames[i:i + 10])
    recorder.close()
    assert [sum(len(b) for b in lg.batches) for lg in loggers] == [30, 30, 1]
    assert [(lg.started, lg.closed) for lg in loggers] == [(1, 1)] * 3
    ticks = [int(t) for lg in loggers for b in lg.batches for t in b.ticks]
    assert ticks == list(range(61))                       # one timeline across the parts
    assert all(lg.batches[0].layouts for lg in loggers)   # each part has the layout
    assert recorder.stats.parts == 3 and recorder.stats.segments == 1


def test_recording_parts_are_the_file_and_the_parts_after_it(tmp_path: Path) -> None:
    for name in ("rec.rrd", "rec.2.rrd", "rec.3.rrd", "rec.5.rrd", "other.2.rrd"):
        (tmp_path / name).write_bytes(b"")
    assert recording_parts(tmp_path / "rec.rrd") == [tmp_path / n for n in
                                                     ("rec.rrd", "rec.2.rrd", "rec.3.rrd")]
    assert part_path(tmp_path / "rec.rrd", 1) == tmp_path / "rec.rrd"
