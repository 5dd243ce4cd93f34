"""Scenario files: built-ins load, bad files fail with a clear reason, layouts keep the
paper's assumptions."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim_server.config import ScenarioError, load_scenario, parse_scenario
from sim_server.layout import generate_layout


@pytest.mark.parametrize("name", ["wargame", "spread"])
@pytest.mark.parametrize("agents", [3, 4])
def test_builtins_load(name: str, agents: int) -> None:
    s = load_scenario(name, agents=agents)
    assert s.name == name and s.uav.count == agents and s.n_targets == agents
    assert s.radar.count == (4 if name == "wargame" else 0)
    assert s.episode.max_steps == 1000 and s.area.size_m == 10_000


@pytest.mark.parametrize(("table", "message"), [
    ({"name": "x", "uav": {"colour": "red"}}, "unknown key 'colour'"),
    ({"name": "x", "uav": {"count": "three"}}, "'count' must be int"),
    ({"name": "x", "uav": {"count": True}}, "'count' must be int"),
    ({"name": "x", "uav": {"v_min": 40.0, "v_max": 35.0}}, "v_min < v_max"),
    ({"name": "x", "episode": {"dt": 0}}, "dt must be positive"),
    ({"name": "x", "origin": {"lat": 91.0}}, "lat must be within"),
    ({"name": "x", "reward": {"arrival_bonus": float("nan")}}, "must be finite"),
    ({"name": "x", "radar": 3}, "must be a table"),
    ({"uav": {}}, "missing key 'name'"),
    ({"name": "x", "extra": 1}, "unknown key 'extra'"),
])
def test_bad_tables_are_refused_with_the_reason(table: dict, message: str) -> None:
    with pytest.raises(ScenarioError, match=message):
        parse_scenario(table, "test.toml")


def test_bad_files(tmp_path: Path) -> None:
    broken = tmp_path / "broken.toml"
    broken.write_text("name = \n")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(str(broken))
    with pytest.raises(ScenarioError, match="does not exist"):
        load_scenario(str(tmp_path / "missing.toml"))
    with pytest.raises(ScenarioError, match=r"unknown scenario .nope.*spread.*wargame"):
        load_scenario("nope")


def test_infeasible_layout_is_a_clear_error() -> None:
    s = parse_scenario({"name": "crowded", "area": {"size_m": 3000.0},
                        "radar": {"count": 8, "detection_range_m": 1500.0}})
    with pytest.raises(ScenarioError, match="cannot place"):
        generate_layout(s, np.random.default_rng(0))


@pytest.mark.e2e
@pytest.mark.parametrize("flags", [["--scenario", "nope"], ["--agents", "0"],
                                   ["--worlds", "-2"], ["--mode", "fast"],
                                   ["--command-timeout", "nan"], ["--sim", "a/b"]])
def test_server_cli_refuses_bad_flags(flags: list[str]) -> None:
    result = subprocess.run([sys.executable, "-m", "apps.server", *flags], capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 2
    assert "error" in result.stderr and "Traceback" not in result.stderr


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from(["wargame", "spread"]), st.integers(3, 4))
def test_layouts_meet_the_paper_assumptions(seed: int, name: str, agents: int) -> None:
    s = load_scenario(name, agents=agents)
    layout = generate_layout(s, np.random.default_rng(seed))
    half = s.area.size_m / 2
    targets, radars, uavs = layout.target_xy, layout.radar_xy, layout.uav_xy
    assert targets.shape == (agents, 2) and uavs.shape == (agents, 2)
    assert radars.shape == (s.radar.count, 2)
    for points in (targets, radars, uavs):
        assert np.all(np.abs(points) <= half)

    def dist(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return np.hypot(*(a[:, None] - b[None]).transpose(2, 0, 1))

    tt = dist(targets, targets) + np.eye(agents) * 1e9
    assert tt.min() > 2 * s.uav.surveillance_range_m          # targets don't overlap
    if len(radars):
        assert dist(targets, radars).min() > s.radar.detection_range_m  # not inside a radar
        assert dist(uavs, radars).min() > s.radar.detection_range_m
    assert dist(uavs, targets).min() > s.target.min_start_distance_m
    same = generate_layout(s, np.random.default_rng(seed))
    np.testing.assert_array_equal(same.target_xy, targets)
