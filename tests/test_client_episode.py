"""A real server subprocess driven over Zenoh by the client for whole episodes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from acs_bridge.client import Client
from acs_bridge.engine import EngineInfo
from acs_bridge.messages import COMMAND_SOURCES, Frame

WGS84_A = 6_378_137.0
WGS84_F = 1 / 298.257223563
WGS84_E2 = WGS84_F * (2 - WGS84_F)
SPEEDS = np.array([35.0, 30.0, 25.0])
"""Commanded speed of each of the three UAVs, m/s."""
EAST = np.array([[2.0, 0.0, 0.0], [5.0, 0.0, 1.0], [0.5, 0.0, -3.0]])
"""Un-normalised directions that all point east (the vertical part must be dropped)."""
NORTH = EAST[:, [1, 0, 2]]
"""The same, pointing north."""
TURNED = 13
"""Steps after which any heading has turned onto the command (180 deg at 15 deg/s) and the
speed has reached it (20 -> 35 m/s at 3 m/s^2)."""


def lla_to_ecef(lla: np.ndarray) -> np.ndarray:
    """WGS84 geodetic (deg, deg, m) to ECEF metres, closed form (independent of pyproj)."""
    lat, lon, h = np.radians(lla[..., 0]), np.radians(lla[..., 1]), lla[..., 2]
    n = WGS84_A / np.sqrt(1 - WGS84_E2 * np.sin(lat) ** 2)
    return np.stack([(n + h) * np.cos(lat) * np.cos(lon), (n + h) * np.cos(lat) * np.sin(lon),
                     (n * (1 - WGS84_E2) + h) * np.sin(lat)], axis=-1)


def scenario_file(tmp_path: Path, text: str) -> str:
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    return str(path)


def check_transition(info: EngineInfo, before: Frame, after: Frame) -> None:
    """What holds for every step: tick +1, positions that agree in ENU, ECEF and lat/lon/alt."""
    assert after.tick == before.tick + 1
    assert after.time_s == after.tick * info.dt
    b, a = before.state.uav, after.state.uav
    moved = a["enu"][0] - b["enu"][0]
    np.testing.assert_allclose(moved[:, :2], a["vel_enu"][0, :, :2] * info.dt, atol=1e-4)
    assert (moved[:, 2] == 0).all()  # fixed flight altitude
    ecef_moved = np.linalg.norm(a["ecef"][0] - b["ecef"][0], axis=-1)
    np.testing.assert_allclose(ecef_moved, np.linalg.norm(moved, axis=-1), atol=1e-6)
    np.testing.assert_allclose(lla_to_ecef(a["lla"][0]), a["ecef"][0], atol=1e-3)
    flight_alt = info.origin[2] + info.details["flight_altitude_m"]
    assert (np.abs(a["lla"][0, :, 2] - flight_alt) < 10.0).all()
    assert (np.hypot(*a["vel_enu"][0, :, :2].T) <= info.v_max + 1e-4).all()


def test_whole_episode_east_then_north_until_truncated(start_server, endpoint,
                                                       tmp_path: Path) -> None:
    path = scenario_file(tmp_path, 'name = "short"\n[uav]\ncount = 3\n'
                                   '[episode]\nmax_steps = 60\n')
    start_server(endpoint, "--scenario", path, sim="episode")
    with Client(sim="episode", connect=endpoint, agent="pilot") as client:
        info = client.info.engine
        assert (client.info.mode, info.agents, info.max_steps) == \
            ("lockstep", ("uav_0", "uav_1", "uav_2"), 60)
        frame = client.reset(seed=3)
        assert frame.tick == 0 and frame.applied_velocity is None
        for step in range(1, 61):
            direction, unit = (EAST, [1.0, 0.0, 0.0]) if step <= 30 else (NORTH, [0.0, 1.0, 0.0])
            before, frame = frame, client.step(SPEEDS[None], direction[None])
            check_transition(info, before, frame)
            np.testing.assert_array_equal(frame.applied_velocity, SPEEDS[None].astype(np.float32))
            np.testing.assert_array_equal(frame.applied_direction[0], np.tile(unit, (3, 1)))
            assert (frame.applied_source == COMMAND_SOURCES["command"]).all()
            assert frame.state.episode_step[0] == step
            assert not frame.state.terminated[0]
            assert frame.state.truncated[0] == (step == 60)
            if step % 30 > TURNED:  # settled: fly straight at the commanded speed
                lat_lon = frame.state.uav["lla"][0, :, :2] - before.state.uav["lla"][0, :, :2]
                going = lat_lon[:, 1] if step <= 30 else lat_lon[:, 0]  # lon east, lat north
                assert (going > 0).all()
                vel = frame.state.uav["vel_enu"][0]
                np.testing.assert_allclose(vel[:, 1 if step <= 30 else 0], 0.0, atol=1e-3)
                np.testing.assert_allclose(np.hypot(vel[:, 0], vel[:, 1]), SPEEDS, rtol=1e-6)
        ends = [e for e in frame.state.events if e["kind"] == "episode_end"]
        assert [(e["reason"], e["steps"]) for e in ends] == [("truncated", 60)]
        after = client.step(SPEEDS[None], NORTH[None])  # the next step starts episode 1
        assert after.tick == 61 and after.state.reset[0] and after.state.episode[0] == 1
        assert after.state.episode_step[0] == 0 and not after.state.truncated[0]
        assert (after.applied_source == COMMAND_SOURCES["reset"]).all()


def seek(info: EngineInfo, obs: np.ndarray) -> np.ndarray:
    """(N, 3) directions toward each UAV's nearest target not yet found, from the named layout."""
    start, fields = 0, {}
    for f in info.observation:
        fields[f.name] = slice(start, start + f.size)
        start += f.size
    rel = obs[:, fields["target_rel"]].reshape(len(obs), -1, 2)
    found = obs[0, fields["target_found"]] > 0.5
    distance = np.where(found[None], np.inf, np.hypot(rel[..., 0], rel[..., 1]))
    nearest = rel[np.arange(len(obs)), np.argmin(distance, axis=1)]
    return np.concatenate([nearest, np.zeros((len(obs), 1))], axis=1)


def test_whole_episode_seeking_targets_until_terminated(start_server, endpoint,
                                                        tmp_path: Path) -> None:
    path = scenario_file(tmp_path, 'name = "seek"\n[uav]\ncount = 2\n[radar]\ncount = 0\n')
    start_server(endpoint, "--scenario", path, sim="seek")
    with Client(sim="seek", connect=endpoint, agent="seeker") as client:
        info = client.info.engine
        frame = client.reset(seed=8)
        arrivals = []
        while not (frame.state.terminated[0] or frame.state.truncated[0]):
            before = frame
            frame = client.step(np.full((1, 2), info.v_max), seek(info, frame.state.obs[0])[None])
            check_transition(info, before, frame)
            arrivals += [e for e in frame.state.events if e["kind"] == "arrival"]
        assert frame.state.terminated[0] and not frame.state.truncated[0]
        assert frame.state.episode_step[0] < info.max_steps
        assert sorted(e["target"] for e in arrivals) == [0, 1]
        assert frame.state.target["found"][0].all()
        ends = [e for e in frame.state.events if e["kind"] == "episode_end"]
        assert [(e["reason"], e["arrivals"]) for e in ends] == [("terminated", 2)]


def test_a_listen_only_client_refuses_to_command(start_server, endpoint: str) -> None:
    start_server(endpoint, sim="listen")
    with Client(sim="listen", connect=endpoint, agent="watcher", commands=False) as client:
        frame = client.reset(seed=1)
        assert frame.tick == 0
        with pytest.raises(RuntimeError, match="listen-only"):
            client.send(np.full((1, 3), 20.0), np.tile([1.0, 0.0, 0.0], (1, 3, 1)))


def test_closing_a_client_twice_is_harmless(start_server, endpoint: str) -> None:
    start_server(endpoint, sim="twice")
    client = Client(sim="twice", connect=endpoint, agent="twice")
    client.close()
    client.close()   # Zenoh raises ZError on a second undeclare; the client must not
    with client:     # and leaving a with-block after an explicit close is the same
        pass
