"""The evaluator's bounded episode log: the same report as before while every record is kept,
exact totals and a bounded list beyond, every record streamed to JSON lines on request."""

from __future__ import annotations

import io
import json
import math

import numpy as np
import pytest

from acs_bridge.local import LocalBackend
from agents.evaluation.episode_log import KEPT_INTERRUPTED, EpisodeLog
from agents.evaluation.episode_stats import EpisodeStats, Moments
from agents.evaluation.metrics import EpisodeRecord, EpisodeTracker, InterruptedEpisode, summarise
from agents.pilots.scripted import GreedyPolicy
from sim_server.config import load_scenario
from sim_server.engine import AcsEngine


def records(n: int, seed: int = 0) -> list[EpisodeRecord]:
    """``n`` random episode records."""
    rng = np.random.default_rng(seed)
    return [EpisodeRecord(world=int(rng.integers(8)), episode=i, steps=int(rng.integers(1, 400)),
                          arrivals=int(rng.integers(4)), detections=int(rng.integers(4)),
                          collisions=int(rng.integers(3)), success=bool(rng.integers(2)),
                          reason="terminated") for i in range(n)]


def filled(items: list[EpisodeRecord], keep: int, run: str = "r1") -> EpisodeLog:
    book = EpisodeLog(keep=keep)
    for record in items:
        book.add(record, run)
    return book


def without_list(report: dict) -> dict:
    return {k: v for k, v in report.items() if k != "per_episode"}


def assert_same_totals(got: dict, want: dict) -> None:
    """``got`` has ``want``'s summary: counts, means and success rate exactly (integer
    totals), intervals to float rounding."""
    for key, value in without_list(want).items():
        if key.endswith("_ci95"):
            assert math.isclose(got[key], value, rel_tol=1e-12), key
        else:
            assert got[key] == value or (math.isnan(got[key]) and math.isnan(value)), key


def test_moments_give_numpys_mean_and_a_close_interval() -> None:
    values = np.random.default_rng(1).integers(0, 500, 3001)
    moments = Moments()
    for v in values.tolist():
        moments.add(v)
    mean, half = moments.mean_and_interval()
    assert mean == float(np.mean(values))   # exact: integer sums
    assert math.isclose(half, 1.96 * np.std(values, ddof=1) / math.sqrt(len(values)),
                        rel_tol=1e-12)
    assert all(math.isnan(x) for x in Moments().mean_and_interval())
    one = Moments()
    one.add(7)
    assert one.mean_and_interval() == (7.0, 0.0)


def test_while_every_record_is_kept_the_report_is_summarise_bit_for_bit() -> None:
    items = records(500)
    report = filled(items, keep=500).report(["r1"])
    old = summarise(items)
    assert {k: report[k] for k in old} == old
    assert report["per_episode_left_out"] == 0 and report["interrupted_left_out"] == 0


def test_beyond_the_cap_totals_count_every_episode_and_the_list_is_bounded() -> None:
    items = records(2000, seed=2)
    book = filled(items, keep=25)
    report = book.report(["r1"])
    old = summarise(items)
    assert len(book.kept) == 25 and report["per_episode"] == old["per_episode"][:25]
    assert report["per_episode_left_out"] == 1975
    assert_same_totals(report, old)
    assert report["runs"] == [{"run": "r1", **book.summary(), "interrupted": 0}]
    assert EpisodeStats().summary()["episodes"] == 0


def test_runs_are_summarised_apart_and_interrupted_episodes_are_capped_but_counted() -> None:
    first, second = records(30, seed=3), records(12, seed=4)
    book = EpisodeLog(keep=20)
    for record in first:
        book.add(record, "a")
    for record in second:
        book.add(record, "b")
    for i in range(KEPT_INTERRUPTED + 50):
        book.add_interrupted(InterruptedEpisode("a" if i % 2 else "b", i % 8, i, 3,
                                                "lost_frames"))
    report = book.report(["a", "b", "a", "c"])
    assert [r["run"] for r in report["runs"]] == ["a", "b", "c"]
    a, b, c = report["runs"]
    assert a["episodes"] == 30 and b["episodes"] == 12 and c["episodes"] == 0
    assert_same_totals(a, summarise(first))   # 20 of its 30 kept: from the totals
    assert_same_totals(b, summarise(second))  # none kept
    assert b["interrupted"] == (KEPT_INTERRUPTED + 50) // 2
    assert math.isnan(c["success_rate"])
    assert report["episodes"] == 42 and report["per_episode_left_out"] == 22
    assert len(report["interrupted"]) == KEPT_INTERRUPTED
    assert report["interrupted_left_out"] == 50
    assert a["interrupted"] + b["interrupted"] == KEPT_INTERRUPTED + 50


def test_every_episode_is_streamed_as_a_json_line_and_flushed_at_each_take() -> None:
    items = records(7, seed=5)
    tracker = EpisodeTracker(n_targets=3)
    stream = io.StringIO()
    book = EpisodeLog(keep=2, stream=stream)
    tracker.records.extend(items)
    tracker.record_runs.extend(["r"] * len(items))
    assert book.take(tracker) == items
    assert tracker.records == [] and tracker.record_runs == [] and tracker.interrupted == []
    lines = [json.loads(line) for line in stream.getvalue().splitlines()]
    assert [line["episode"] for line in lines] == list(range(7))
    assert all(line["run"] == "r" for line in lines) and len(book.kept) == 2


def test_a_negative_cap_is_refused() -> None:
    with pytest.raises(ValueError, match="at least 0"):
        EpisodeLog(keep=-1)


@pytest.mark.parametrize("keep", [10_000, 3])
def test_the_log_fed_from_a_simulation_matches_the_tracker_alone(keep: int) -> None:
    """Real frames of 8 greedy worlds: the log drained every frame gives the tracker's
    summary (bit for bit while it keeps everything), and holds at most ``keep`` records."""
    with LocalBackend(AcsEngine(load_scenario("wargame", agents=3), n_worlds=8)) as backend:
        greedy = GreedyPolicy(backend.info.engine)
        n_targets = backend.info.engine.n_targets
        whole, drained, book = EpisodeTracker(n_targets), EpisodeTracker(n_targets), \
            EpisodeLog(keep=keep)
        frame = backend.reset(seed=32)
        for _ in range(400):
            for tracker in (whole, drained):
                tracker.add(frame)
            book.take(drained)
            assert len(drained.records) == 0 and len(book.kept) <= keep
            frame = backend.step(*greedy.act(np.asarray(frame.state.obs)))
    old, report = summarise(whole.records), book.report([frame.run])
    assert old["episodes"] > 3
    if keep >= old["episodes"]:
        assert {k: report[k] for k in old} == old
    else:
        assert report["per_episode_left_out"] == old["episodes"] - keep
        assert_same_totals(report, old)
