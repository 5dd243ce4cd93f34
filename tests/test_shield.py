"""The radar shield: clear headings pass, blocked ones turn to the closest clear one."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

from acs_bridge.local import LocalBackend
from agents.learn.flight import FlightOptions
from agents.learn.overrides import resolve
from agents.pilots.learned import LearnedPolicy
from agents.pilots.options import shield_for
from agents.pilots.shield import Goals, RadarShield, shield_headings, turned_toward
from sim_server.config import load_scenario
from sim_server.engine import AcsEngine
from study.in_process import summary_in_process

SHIPPED_3 = "policies/wargame3-maddpg/policy.pt"
RADAR = np.array([[[0.0, 0.0]]])
RADIUS = np.array([[1750.0]])


def heading(deg: float) -> np.ndarray:
    return np.array([[[np.cos(np.radians(deg)), np.sin(np.radians(deg))]]])


def clear_of_the_disc(pos: np.ndarray, h: np.ndarray, reach: float) -> bool:
    points = pos[0, 0] + np.linspace(0, reach, 200)[:, None] * h[0, 0]
    return bool((np.linalg.norm(points, axis=-1) > RADIUS[0, 0]).all())


def test_a_clear_heading_passes_unchanged() -> None:
    pos, h = np.array([[[-3000.0, 2000.0]]]), heading(0.0)
    assert np.array_equal(shield_headings(pos, h, h, RADAR, RADIUS), h)


def test_a_heading_into_a_radar_turns_to_a_tangent_that_clears_it() -> None:
    pos, h = np.array([[[-2500.0, 0.0]]]), heading(0.0)   # straight at it, 750 m from the disc
    safe = shield_headings(pos, h, h, RADAR, RADIUS)
    assert not clear_of_the_disc(pos, h, 900.0) and clear_of_the_disc(pos, safe, 5000.0)
    assert 30.0 < abs(np.degrees(np.arctan2(safe[0, 0, 1], safe[0, 0, 0]))) < 60.0


def test_the_side_follows_the_current_turn() -> None:
    pos, h = np.array([[[-2500.0, 0.0]]]), heading(0.0)
    for own, sign in ((heading(20.0), 1), (heading(-20.0), -1)):
        safe = shield_headings(pos, h, own, RADAR, RADIUS)
        assert np.sign(safe[0, 0, 1]) == sign


def test_inside_a_disc_the_heading_leads_out() -> None:
    pos, h = np.array([[[-1600.0, 0.0]]]), heading(0.0)   # inside the margin, facing in
    safe = shield_headings(pos, h, h, RADAR, RADIUS)
    assert np.dot(safe[0, 0], -pos[0, 0]) < 0             # away from the centre


def test_the_shield_keeps_the_shipped_policy_out_of_more_radars() -> None:
    backend = LocalBackend(AcsEngine(load_scenario("wargame", agents=3), n_worlds=16))
    policy = LearnedPolicy.from_checkpoint(SHIPPED_3, backend.info.engine)
    reports = []
    for flying in (policy, RadarShield(policy, 250.0, backend.info.engine.v_min)):
        reports.append(summary_in_process(backend, flying, 32, seed=12345))
    plain, shielded = reports
    assert shielded["detections_per_episode"] < 0.5 * plain["detections_per_episode"]
    assert shielded["success_rate"] > plain["success_rate"]


def test_the_margin_is_a_checked_optional_flight_option() -> None:
    assert "shield_margin_m" not in FlightOptions().to_dict()
    assert FlightOptions(shield_margin_m=250.0).to_dict()["shield_margin_m"] == 250.0
    with pytest.raises(ValueError, match="shield_margin_m"):
        FlightOptions(shield_margin_m=-1.0)
    with pytest.raises(ValueError, match="shield_margin_m"):
        FlightOptions(shield_margin_m=float("nan"))
    with pytest.raises(ValueError, match="margin"):
        RadarShield(object(), 0.0, 12.0)


def test_a_checkpoint_flown_with_the_shield_keeps_its_weights(tmp_path: Path) -> None:
    from agents.learn.checkpoint import load_checkpoint
    from study.flown import FlownRun, write_flown_copy

    run = FlownRun("wargame3-maddpg", 2, "wargame", 3, "maddpg", 2)
    out = write_flown_copy(Path(SHIPPED_3), tmp_path / "shielded.pt", run)
    before, after = load_checkpoint(SHIPPED_3), load_checkpoint(out)
    assert after.flight.shield_margin_m == 250.0 and before.flight.shield_margin_m == 0.0
    assert after.flight.shield_version == 2 and after.hparams == before.hparams
    assert after.meta["flown_from"] == SHIPPED_3
    for a, b in zip(before.learner.actors.parameters(), after.learner.actors.parameters(),
                    strict=True):
        assert torch.equal(a, b)


def test_turning_toward_a_heading_is_limited_and_takes_the_short_way() -> None:
    own, limit = heading(0.0)[0, 0], np.radians(15.0)
    for wanted_deg, flown_deg in ((10.0, 10.0), (90.0, 15.0), (-170.0, -15.0), (170.0, 15.0)):
        flown = turned_toward(own, heading(wanted_deg)[0, 0], limit)
        assert np.degrees(np.arctan2(flown[1], flown[0])) == pytest.approx(flown_deg)
        assert np.linalg.norm(flown) == pytest.approx(1.0)


def test_version_2_catches_a_command_that_points_away_but_flies_the_uav_in() -> None:
    """Heading straight at the radar, commanded 170 deg round: the engine turns 15 deg, so
    the UAV flies on toward the disc, though the command itself points away from it."""
    pos, own, command = np.array([[[-2000.0, 0.0]]]), heading(0.0), heading(170.0)
    assert np.array_equal(shield_headings(pos, command, own, RADAR, RADIUS), command)   # v1
    flown = turned_toward(own, command, np.radians(15.0))
    safe = shield_headings(pos, command, own, RADAR, RADIUS, flown=flown)
    assert not np.array_equal(safe, command)
    assert clear_of_the_disc(pos, safe, 3000.0)


def test_version_2_lets_a_path_reach_a_target_before_a_radar() -> None:
    pos, h = np.array([[[-3000.0, 0.0]]]), heading(0.0)   # disc edge 1250 m ahead
    target = np.array([[[-2000.0, 50.0]]])                 # passed 1000 m before the disc
    goals = Goals(target, np.array([[True]]), 300.0)
    blocked = shield_headings(pos, h, h, RADAR, RADIUS, lookahead_m=1500.0)
    reached = shield_headings(pos, h, h, RADAR, RADIUS, lookahead_m=1500.0, goals=goals)
    assert not np.array_equal(blocked, h) and np.array_equal(reached, h)
    found = Goals(target, np.array([[False]]), 300.0)     # a found target opens nothing
    assert not np.array_equal(
        shield_headings(pos, h, h, RADAR, RADIUS, lookahead_m=1500.0, goals=found), h)
    assert goals.reach(h[:, :, None, :], pos)[0, 0, 0] == pytest.approx(
        1000.0 - np.sqrt((0.8 * 300.0) ** 2 - 50.0 ** 2))   # where it enters 0.8 x range


def test_the_version_is_checked_written_with_the_shield_and_old_checkpoints_keep_1() -> None:
    assert "shield_version" not in FlightOptions().to_dict()
    assert FlightOptions(shield_margin_m=250.0).to_dict()["shield_version"] == 2
    assert FlightOptions.from_dict({"shield_margin_m": 250.0}, saved=True).shield_version == 1
    assert FlightOptions.from_dict({"shield_margin_m": 250.0}).shield_version == 2
    assert resolve("maddpg", {"shield_margin_m": 100.0}).flight.shield_version == 2
    assert FlightOptions.from_dict(
        FlightOptions(shield_margin_m=250.0).to_dict()).shield_version == 2
    with pytest.raises(ValueError, match="shield_version"):
        FlightOptions(shield_margin_m=250.0, shield_version=3)


def test_the_look_ahead_is_a_checked_optional_flight_option_the_agent_flies() -> None:
    assert "shield_lookahead_m" not in FlightOptions(shield_margin_m=250.0).to_dict()
    assert FlightOptions(shield_margin_m=1.0,
                         shield_lookahead_m=450.0).to_dict()["shield_lookahead_m"] == 450.0
    with pytest.raises(ValueError, match="shield_lookahead_m"):
        FlightOptions(shield_lookahead_m=0.0)
    backend = LocalBackend(AcsEngine(load_scenario("wargame", agents=3), n_worlds=2))
    assert shield_for(object(), 250.0, 2, backend.info.engine, 450.0).lookahead_m == 450.0


def test_version_2_takes_the_engine_figures_and_drops_a_part_it_lacks() -> None:
    backend = LocalBackend(AcsEngine(load_scenario("wargame", agents=3), n_worlds=2))
    info = backend.info.engine
    v2 = shield_for(object(), 250.0, 2, info)
    assert v2.turn_max_rad == pytest.approx(np.radians(15.0) * info.dt)
    assert v2.sensing_m == 300.0
    v1 = shield_for(object(), 250.0, 1, info)
    assert v1.turn_max_rad == 0.0 and v1.sensing_m == 0.0
    bare = dataclasses.replace(info, details={"surveillance_range_m": float("nan")})
    lacking = shield_for(object(), 250.0, 2, bare)
    assert lacking.turn_max_rad == 0.0 and lacking.sensing_m == 0.0


def test_version_2_keeps_the_shipped_policy_out_of_more_radars_than_version_1() -> None:
    backend = LocalBackend(AcsEngine(load_scenario("wargame", agents=3), n_worlds=16))
    info = backend.info.engine
    policy = LearnedPolicy.from_checkpoint(SHIPPED_3, info)
    detected = []
    for version in (1, 2):
        flying = shield_for(policy, 250.0, version, info)
        report = summary_in_process(backend, flying, 48, seed=12345)
        detected.append(report["detections_per_episode"])
    print("UAVs detected per episode, versions 1 and 2:", detected)
    assert detected[1] < detected[0]
