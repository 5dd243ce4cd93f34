"""Top-down pictures of evaluation episodes: what is recorded, the PNG, the command line."""

import json
from pathlib import Path

import numpy as np
import pytest

from acs_bridge.local import LocalBackend
from agents.pilots.shield import RadarShield
from launch.atomic import write_bytes_atomic
from sim_server.config import load_scenario
from sim_server.engine import AcsEngine
from study import episode_drawing as drawing
from study import episode_pictures as ep
from study.results_doc import episodes_parts

STEPS = 40


@pytest.fixture(scope="module")
def flown() -> tuple[list[ep.EpisodeTrack], LocalBackend]:
    backend = LocalBackend(AcsEngine(load_scenario("wargame", agents=3), n_worlds=2))
    policy, how = ep.policy_for("planner", backend.info.engine)
    assert how.startswith("scripted")
    return ep.record_tracks(backend, policy, 1, max_steps=STEPS), backend


def test_an_episode_records_tracks_layout_and_events(flown) -> None:
    tracks, backend = flown
    (track,) = tracks
    info = backend.info.engine
    assert track.world == 0 and track.steps == STEPS
    assert track.track.shape == (STEPS + 1, info.n_agents, 3)
    half = 5000.0   # the 10 km area; in 40 s at most 35 m/s a UAV gets 1.4 km further
    assert np.all(np.abs(track.track[0, :, :2]) <= half)
    assert np.all(np.abs(track.track[..., :2]) <= half + STEPS * info.v_max)
    assert np.all(np.linalg.norm(np.diff(track.track, axis=0), axis=-1) <= info.v_max * 1.01)
    assert track.radars.shape == (info.n_radars, 3) and track.ranges.shape == (info.n_radars,)
    assert np.all(track.ranges == 1500.0)
    assert track.targets.shape == (info.n_targets, 3) and track.found.dtype == bool
    assert track.outcome is None   # cut by the step cap: the planner needs 87 steps here
    assert all(0 < s.step <= STEPS for s in track.detections + track.arrivals)
    head, tail = drawing.outcome_text(track)
    assert head == f"cut at {STEPS} steps" and "targets found" in tail


def test_the_picture_is_a_png(flown, tmp_path: Path) -> None:
    tracks, _ = flown
    png = drawing.plot_episodes([("planner", tracks), ("planner again", tracks)])
    assert png.startswith(b"\x89PNG\r\n\x1a\n") and len(png) > 20_000
    out = write_bytes_atomic(tmp_path / "figures" / "episodes.png", png)
    assert out.read_bytes() == png and not list(out.parent.glob(".*.tmp"))
    assert drawing.view_half_km(tracks, 10_000.0) >= 5.2


def test_checkpoints_fly_with_their_options(flown) -> None:
    _, backend = flown
    info = backend.info.engine
    specs = [spec for _, spec in ep.default_rows(Path("policies"))]
    assert specs[0] == "planner" and specs[-1].endswith("wargame3-maddpg/policy.pt")
    assert len(specs) == len(set(specs))          # the best learner once, not twice
    trained_with_rules = "policies/wargame3-maddpg-shield2-home1000-full/policy.pt"
    alone, how = ep.policy_for(trained_with_rules, info)   # flown alone, as acs-agent does
    assert not isinstance(alone, RadarShield) and how == "MADDPG, the actor alone"


@pytest.mark.parametrize("argv", [["--episodes", "0"], ["--episodes", "x"], ["--bogus"],
                                  ["--episodes", "4", "--worlds", "3"],
                                  ["--max-steps", "0"]])
def test_bad_flags_exit_2(argv: list[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        ep.main(argv)
    assert exc.value.code == 2


def test_a_missing_checkpoint_is_said(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert ep.main(["--policies", str(tmp_path), "--out", str(tmp_path / "x.png")]) == 2
    assert "names no policy for wargame3" in capsys.readouterr().err
    (tmp_path / "best.json").write_text(json.dumps({"wargame3": "gone"}))
    assert ep.main(["--policies", str(tmp_path), "--out", str(tmp_path / "x.png")]) == 2
    assert f"no checkpoint {tmp_path / 'gone' / 'policy.pt'}" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()


def test_the_results_page_shows_the_picture_when_there(tmp_path: Path) -> None:
    assert episodes_parts(tmp_path, "wargame", 3) == []
    (tmp_path / "figures").mkdir()
    (tmp_path / "figures" / "episodes-wargame3.png").write_bytes(b"\x89PNG")
    parts = episodes_parts(tmp_path, "wargame", 3)
    assert parts[-1] == "![evaluation episodes, wargame with 3 UAVs](figures/episodes-wargame3.png)"
