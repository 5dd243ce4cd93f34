"""Evaluator metrics on scripted episodes equal hand-computed values."""

import math

import numpy as np

from acs_bridge.messages import Command
from acs_bridge.stepper import Stepper
from agents.evaluation.metrics import EpisodeTracker, markdown_table, summarise
from sim_server.config import parse_scenario
from sim_server.engine import AcsEngine


def scripted_run() -> list:
    """Two UAVs; episode 0 ends by termination at step 3 with uav_0 detected once and one
    collision; episode 1 is truncated at its 5-step limit with nothing found."""
    engine = AcsEngine(parse_scenario({"name": "m", "uav": {"count": 2}, "radar": {"count": 1},
                                       "episode": {"max_steps": 5}}), 1)
    stepper = Stepper(engine, "m")
    stepper.reset(seed=0)
    w = engine.worlds
    w.pos[0] = [[0, 0], [30, 0]]                  # in contact from step 1
    w.heading[0] = 0.0
    w.speed[0] = 12.0
    w.target_xy[0] = [[300 + 36, 0], [300 + 66, 0]]  # reached on step 3 (x = 36 and 66)
    w.radar_xy[0] = [[-1480, 0]]                   # step 1 only: uav_0 at x=12 is 1492 m away
    frames = [stepper.latest]
    east = np.tile([1.0, 0.0, 0.0], (1, 2, 1))
    for tick in range(9):
        command = Command("s", stepper.tick, engine.names, np.full((1, 2), 12.0), east)
        frames.append(stepper.step(command))
        if tick == 3:                              # the reset step drew a new layout: move the
            w.target_xy[0] = [[4000, 4000], [-4000, 4000]]  # targets far away for episode 1
            w.radar_xy[0] = [[-4000, -4000]]
            w.pos[0] = [[0, 0], [0, 1000]]
    return frames


def test_tracker_counts_match_the_script() -> None:
    tracker = EpisodeTracker(n_targets=2)
    for frame in scripted_run():
        tracker.add(frame)
    first, second = tracker.records
    assert (first.steps, first.arrivals, first.detections, first.collisions, first.reason) == \
        (3, 2, 1, 1, "terminated")
    assert not first.success
    assert (second.steps, second.arrivals, second.detections, second.collisions,
            second.reason) == (5, 0, 0, 0, "truncated")
    report = summarise(tracker.records)
    assert report["episodes"] == 2
    assert report["steps_per_episode"] == 4.0
    assert report["arrivals_per_episode"] == 1.0
    assert report["detections_per_episode"] == 0.5
    assert report["success_rate"] == 0.0
    assert math.isclose(report["steps_per_episode_ci95"], 1.96 * np.std([3, 5], ddof=1) /
                        math.sqrt(2))
    table = markdown_table(report, "scripted")
    assert "| scripted | 2 | 4.00 ± 1.96 | 1.00 ± 1.96 |" in table


def test_episodes_joined_midway_are_not_counted() -> None:
    frames = scripted_run()
    tracker = EpisodeTracker(n_targets=2)
    for frame in frames[2:]:          # joined after episode 0 started
        tracker.add(frame)
    assert [r.episode for r in tracker.records] == [1]


def test_episodes_that_ended_before_the_start_point_are_not_counted() -> None:
    frames = scripted_run()
    first_end = next(f for f in frames if f.state.events and any(
        e["kind"] == "episode_end" for e in f.state.events))
    for after, counted, left_out in ((first_end.tick, [1], 1), (first_end.tick - 1, [0, 1], 0)):
        tracker = EpisodeTracker(n_targets=2, counts_after=(first_end.run, after))
        for frame in frames:
            tracker.add(frame)
        assert [r.episode for r in tracker.records] == counted
        assert tracker.ended_before_start == left_out
    other_run = EpisodeTracker(n_targets=2, counts_after=("another-run", 10**6))
    for frame in frames:
        other_run.add(frame)
    assert [r.episode for r in other_run.records] == [0, 1]
