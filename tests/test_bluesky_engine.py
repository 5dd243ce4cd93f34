"""The ``bluesky`` engine: BlueSky in its own process, driven over its network protocol.

Needs ``bluesky-simulator`` (the gateway's optional ``bluesky`` extra); without it every test
that needs BlueSky is skipped, saying so. Every BlueSky process a test starts is stopped at
teardown, also on failure (the last test checks none is left).
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest
from faults import wait_gone
from pyproj import Geod

from acs_bridge import keys
from acs_bridge.client import Client
from acs_bridge.messages import error_from_bytes
from sim_server.config import load_scenario
from sim_server.engines import make_engine

try:
    metadata.version("bluesky-simulator")
    HAVE_BLUESKY = True
except metadata.PackageNotFoundError:
    HAVE_BLUESKY = False

NOT_INSTALLED = ("bluesky-simulator is not installed (pip install 'bluesky-simulator==1.1.1', "
                 "the gateway's [bluesky] extra)")
if not HAVE_BLUESKY:
    pytest.skip(NOT_INSTALLED, allow_module_level=True)
needs_bluesky = pytest.mark.skipif(not HAVE_BLUESKY, reason=NOT_INSTALLED)

from sim_server.engines.bluesky_engine import (  # noqa: E402  (imports no BlueSky itself)
    KNOT,
    BlueskyEngine,
    BlueskyError,
    cas_to_tas,
    compass_deg,
    tas_to_cas,
)

WGS84 = Geod(ellps="WGS84")
SPHERE_DISTANCE = 0.003
"""BlueSky flies on a sphere: the distance flown may differ from the WGS84 geodesic by this
fraction (measured: 0.16 % farther at 40 deg N, heading north-east)."""
SPHERE_BEARING_DEG = 0.2
"""... and its bearing by this much (measured: up to about 0.1 deg)."""

STARTED: list[int] = []
"""Server pids of every BlueSky this module started (the last test checks they are gone)."""


def started(engine: BlueskyEngine) -> BlueskyEngine:
    STARTED.append(engine.movement.process.popen.pid)
    return engine


def running_bluesky() -> list[int]:
    """Processes (not zombies) of the groups of every BlueSky this module started."""
    alive = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) in STARTED and fields[0] != "Z":
            alive.append(int(stat.parent.name))
    return alive


@pytest.fixture(scope="module", autouse=True)
def no_bluesky_left_behind() -> None:
    """After the module (its engine fixture closed too): no BlueSky process is left."""
    yield
    left = wait_gone(running_bluesky(), 5.0)   # SIGTERM, then SIGKILL: give the group time
    assert not left and not running_bluesky(), f"BlueSky processes left running: {left}"


@pytest.fixture(scope="module")
def engine() -> BlueskyEngine:
    """One wargame engine (K=2, N=3) for the module: BlueSky takes seconds to start."""
    if not HAVE_BLUESKY:
        pytest.skip("bluesky-simulator is not installed")
    built = started(make_engine("bluesky", "wargame", 3, 2))
    yield built
    built.close()


def fly(engine: BlueskyEngine, seconds: int, speed: float, heading_deg: float) -> list:
    """Reset (seed 0) and fly every UAV ``seconds`` at ``speed`` toward compass
    ``heading_deg``; return the frames."""
    frames = [engine.reset(0)]
    k, n = engine.info.n_worlds, engine.info.n_agents
    rad = np.radians(heading_deg)
    direction = np.zeros((k, n, 3))
    direction[..., 0], direction[..., 1] = np.sin(rad), np.cos(rad)
    for _ in range(seconds):
        frames.append(engine.step(np.full((k, n), speed), direction))
    return frames


def test_unit_conversions_at_the_boundary() -> None:
    tas = np.array([12.0, 22.0, 35.0])
    for h in (0.0, 1500.0, 3000.0):
        np.testing.assert_allclose(cas_to_tas(tas_to_cas(tas, h), h), tas, rtol=1e-12)
    np.testing.assert_allclose(tas_to_cas(tas, 0.0), tas, rtol=1e-9)  # sea level: CAS = TAS
    assert (tas_to_cas(tas, 1500.0) < tas).all()                       # thinner air aloft
    east, north = [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]
    np.testing.assert_allclose(compass_deg(np.array([north, east, [-1.0, 0, 0], [0, -1.0, 0]])),
                               [0.0, 90.0, 270.0, 180.0])
    assert KNOT == 0.514444  # BlueSky's knot, not 1852/3600


@needs_bluesky
def test_builds_and_describes_itself(engine: BlueskyEngine) -> None:
    info = engine.info
    assert (info.engine, info.n_agents, info.n_worlds) == ("bluesky", 3, 2)
    assert info.details["aircraft"] == "EC35"
    assert info.details["bluesky_version"] == metadata.version("bluesky-simulator")
    assert (info.v_min, info.v_max) == (12.0, 35.0)  # the EC135 holds the wargame's range
    frame = engine.reset(0)
    assert frame.obs.shape == (2, 3, info.obs_size) and frame.reset.all()
    # constant BlueSky altitude = the flight plane's height at the origin: within the
    # curvature drop (d^2 / 2R, < 5 m inside the area) below ENU up = 1000 m
    up = frame.uav["enu"][..., 2]
    assert (up <= 1000.0 + 1e-3).all() and (up > 995.0).all()
    speed, _ = engine.hold_command()
    np.testing.assert_allclose(speed, 20.0, atol=1e-6)  # v_initial, through CAS and back


@needs_bluesky
def test_flies_the_commanded_heading_and_speed(engine: BlueskyEngine) -> None:
    frames = fly(engine, 40, 30.0, 45.0)
    speed = np.hypot(*frames[-1].uav["vel_enu"][..., :2].transpose(2, 0, 1))
    np.testing.assert_allclose(speed, 30.0, atol=1e-3)
    # straight leg once settled (the turn and acceleration are over after 20 s): BlueSky's
    # great circle on a sphere vs the WGS84 geodesic between the same two points
    a, b = frames[20].uav["lla"], frames[40].uav["lla"]
    bearing, _, dist = WGS84.inv(a[..., 1], a[..., 0], b[..., 1], b[..., 0])
    assert np.abs(dist / (20 * 30.0) - 1.0).max() < SPHERE_DISTANCE
    assert np.abs((bearing - 45.0 + 180.0) % 360.0 - 180.0).max() < SPHERE_BEARING_DEG
    assert np.abs(compass_deg(frames[-1].uav["vel_enu"].astype(np.float64)) - 45.0).max() < 1e-6


@needs_bluesky
def test_turns_the_short_way_at_the_autopilots_rate(engine: BlueskyEngine) -> None:
    start = compass_deg(np.asarray(engine.reset(0).uav["vel_enu"], np.float64))
    target = (start[0, 0] - 90.0) % 360.0  # 90 deg to the left
    direction = np.zeros((2, 3, 3))
    direction[..., 0], direction[..., 1] = np.sin(np.radians(target)), np.cos(np.radians(target))
    course = []
    for _ in range(15):
        frame = engine.step(np.full((2, 3), 25.0), direction)
        course.append(compass_deg(np.asarray(frame.uav["vel_enu"][0, 0], np.float64)))
    turned = (start[0, 0] - np.array(course) + 180.0) % 360.0 - 180.0
    assert 5.0 < turned[0] < 20.0        # left, at g tan(25 deg) / v: about 10 deg/s
    assert abs(turned[-1] - 90.0) < 1e-6  # then exactly on the commanded heading


@needs_bluesky
def test_numbers_bluesky_cannot_parse_are_never_sent(engine: BlueskyEngine) -> None:
    # BlueSky's stack refuses exponent notation ("HDG W0U0 5.7e-06"): a heading a hair east
    # of north, and one a hair west of it (-1e-17 % 360 is 360.0), must still fly
    engine.reset(0)
    direction = np.zeros((2, 3, 3))
    direction[..., 1] = 1.0
    direction[0, :, 0], direction[1, :, 0] = 1e-7, -1e-17
    for _ in range(20):  # a 180-degree turn at 12 m/s takes 9 s
        frame = engine.step(np.full((2, 3), 12.000000001), direction)
    assert np.abs((compass_deg(np.asarray(frame.uav["vel_enu"], np.float64)) + 180.0) % 360.0
                  - 180.0).max() < 1e-3


def run(engine: BlueskyEngine, seed: int, steps: int) -> list[bytes]:
    rng = np.random.default_rng(7)
    frames = [engine.reset(seed)]
    for _ in range(steps):
        k, n = engine.info.n_worlds, engine.info.n_agents
        frames.append(engine.step(rng.uniform(12.0, 35.0, (k, n)), rng.normal(size=(k, n, 3))))
    return [np.concatenate([f.uav["lla"].ravel(), f.obs.ravel(), f.reward.ravel()]).tobytes()
            for f in frames]


@needs_bluesky
def test_same_seed_and_commands_give_the_same_trajectory(engine: BlueskyEngine) -> None:
    first = run(engine, 1, 12)
    run(engine, 5, 3)
    assert run(engine, 1, 12) == first


@needs_bluesky
def test_auto_reset_recreates_the_aircraft_at_the_new_layout(tmp_path: Path) -> None:
    path = tmp_path / "short.toml"
    path.write_text('name = "short"\n[uav]\ncount = 2\n[episode]\nmax_steps = 2\n')
    engine = started(make_engine("bluesky", str(path), None, 1))
    try:
        first = engine.reset(0)
        velocity, direction = engine.hold_command()
        frames = [engine.step(velocity, direction) for _ in range(3)]
        assert frames[1].truncated[0] and frames[2].reset[0] and frames[2].episode_step[0] == 0
        fresh = engine.worlds.uav_geodesy().enu  # the new layout on the flight plane
        np.testing.assert_allclose(frames[2].uav["enu"][..., :2], fresh[..., :2], atol=1e-3)
        assert not np.allclose(frames[2].uav["enu"], first.uav["enu"])
        np.testing.assert_allclose(np.hypot(*frames[2].uav["vel_enu"][0, :, :2].T), 20.0,
                                   atol=1e-4)
        # and the next step flies on from there
        assert engine.step(velocity[:, :2], direction[:, :2]).episode_step[0] == 1
    finally:
        engine.close()


@needs_bluesky
def test_a_dead_bluesky_is_reported_at_once_and_a_hung_one_after_the_timeout(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ACS_BLUESKY_STEP_TIMEOUT_S", "3")
    engine = started(BlueskyEngine(load_scenario("wargame", agents=2)))
    try:
        engine.reset(0)
        hold = engine.hold_command()
        engine.step(*hold)
        node = engine.movement.process.pids()[1]
        os.kill(node, signal.SIGSTOP)  # hangs
        began = time.monotonic()
        with pytest.raises(BlueskyError, match=r"did not answer step request .* within 3 s"):
            engine.step(*hold)
        assert time.monotonic() - began < 10.0
        os.kill(node, signal.SIGKILL)  # dies
        began = time.monotonic()
        with pytest.raises(BlueskyError, match=r"went away|did not answer"):
            engine.step(*hold)
        assert time.monotonic() - began < 5.0
    finally:
        engine.close()
    assert not engine.movement.process.pids()


@needs_bluesky
def test_acs_server_exits_non_zero_with_a_clear_error_when_bluesky_dies(
        endpoint: str, tmp_path: Path) -> None:
    from launch.procs import module, start, stop

    server = start(module("apps.server", "--listen", endpoint, "--sim", "bsfault", "--engine",
                          "bluesky", "--scenario", "wargame", "--agents", "2", "--log-level",
                          "WARNING"), stderr=subprocess.PIPE, text=True)
    try:
        with Client(sim="bsfault", connect=endpoint, agent="a", timeout_s=60.0) as client:
            errors: list[dict] = []
            watch = client.session.declare_subscriber(
                keys.error("bsfault"), lambda s: errors.append(error_from_bytes(
                    s.payload.to_bytes())))
            frame = client.reset(0)
            client.step(np.full((1, 2), 20.0), np.tile([1.0, 0.0, 0.0], (1, 2, 1)))
            children = Path(f"/proc/{server.pid}/task/{server.pid}/children").read_text()
            for bluesky in map(int, children.split()):  # BlueSky's server: kill its group
                os.killpg(bluesky, signal.SIGKILL)
            with pytest.raises(Exception):  # noqa: B017  (the server is gone: any error)
                client.step(np.full((1, 2), 20.0), np.tile([1.0, 0.0, 0.0], (1, 2, 1)))
            watch.undeclare()
        failed = [e for e in errors if e["code"] == "engine_failed"]   # said on errors too
        assert failed and "BlueskyError" in failed[0]["reason"] and failed[0]["agent"] is None
        code = server.wait(timeout=60)
        err = server.stderr.read()
        assert code != 0 and frame is not None
        assert "BlueskyError" in err and "BlueSky" in err, err
    finally:
        stop(server)


@pytest.fixture
def bluesky_server(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A BlueSky server started ahead (``python -m sim_server.engines.bluesky_process``),
    exported as ``ACS_BLUESKY_SERVER`` to the processes a test starts."""
    from launch.procs import Child, module

    workdir = tmp_path / "bluesky"
    workdir.mkdir()
    child = Child(module("sim_server.engines.bluesky_process", "--workdir", str(workdir)),
                  stream="stdout", start_new_session=True)
    STARTED.append(child.popen.pid)
    try:
        line = child.wait_line("ACS_BLUESKY_SERVER=", 60.0)
        monkeypatch.setenv("ACS_BLUESKY_SERVER", line.strip().split("=", 1)[1])
        yield
    finally:
        for sig in (signal.SIGTERM, signal.SIGKILL):
            try:
                os.killpg(child.popen.pid, sig)
                child.popen.wait(timeout=5.0)
            except (ProcessLookupError, subprocess.TimeoutExpired):
                continue


@needs_bluesky
@pytest.mark.e2e
def test_acs_train_and_acs_eval_run_on_it_unchanged(tmp_path: Path, bluesky_server) -> None:
    # acs-eval starts its evaluator together with the server, and the evaluator waits 10 s
    # for the server's Zenoh router, which acs-server opens only once its engine is built:
    # BlueSky's start-up (6-25 s) outlasts that, so BlueSky is started ahead here
    from test_engines_e2e import Case
    from test_engines_e2e import test_acs_train_and_acs_eval_run_on_it_unchanged as check

    check(Case("bluesky", 40), tmp_path)


@needs_bluesky
@pytest.mark.e2e
def test_a_server_an_agent_and_acs_viz_run_on_it_unchanged(start_server, endpoint: str,
                                                           tmp_path: Path, procs) -> None:
    from test_engines_e2e import Case
    from test_engines_e2e import test_a_server_an_agent_and_acs_viz_run_on_it_unchanged as check

    check(Case("bluesky", 40), start_server, endpoint, tmp_path, procs)
