"""The client's feeds without Zenoh: real frames of a local backend through a real inbox,
frame checker and gap filler."""

from __future__ import annotations

import dataclasses
import logging

import numpy as np

from acs_bridge.feeds import FrameFeed, MonitorFeed
from acs_bridge.frame_check import FrameChecker
from acs_bridge.inbox import Inbox
from acs_bridge.local import LocalBackend
from acs_bridge.messages import Frame, RemoteInfo
from acs_bridge.observer import GapFiller, Refill
from acs_bridge.rejects import Rejections
from sim_server.config import load_scenario
from sim_server.engine import AcsEngine


def run_frames(n: int) -> tuple[RemoteInfo, list[Frame]]:
    """The info of a local wargame and its frames ``seq`` 0 .. n - 1."""
    with LocalBackend(AcsEngine(load_scenario("wargame", agents=3), n_worlds=1)) as backend:
        frames = [backend.reset(seed=3)]
        frames += [backend.step(np.full((1, 3), 20.0), np.ones((1, 3, 3))) for _ in range(n - 1)]
        return backend.info, frames


def of_run(frame: Frame, run: str) -> Frame:
    return dataclasses.replace(frame, run=run)


class Following:
    """The run being followed, switched by the test (what the client's follower does)."""

    def __init__(self, info: RemoteInfo) -> None:
        self.info = info
        self.rejected = Rejections(logging.getLogger("test"), "frame")
        self.check = FrameChecker(info.sim, self.rejected, lambda: self.info)

    def switch(self, run: str) -> None:
        self.info = dataclasses.replace(self.info, run=run)


def seqs(feed: FrameFeed | MonitorFeed) -> list[int | None]:
    out = []
    while (frame := feed.poll(0.0)) is not None:
        out.append(frame.seq)
    return out


def test_the_frame_feed_hands_over_newer_frames_of_its_run_and_a_put_back_one_first() -> None:
    info, frames = run_frames(4)
    following, inbox = Following(info), Inbox()
    feed = FrameFeed(inbox, following.check, lambda: None)
    for i in (1, 0, 2):
        inbox.put(frames[i].to_bytes())
    inbox.put(of_run(frames[3], "other").to_bytes())
    assert seqs(feed) == [1, 2]                      # seq 0 is older than 1: skipped
    assert following.rejected["foreign_run"] == 1
    feed.put_back(frames[2])
    assert seqs(feed) == [2]
    feed.reset(frames[0])
    inbox.put(frames[0].to_bytes())
    inbox.put(frames[1].to_bytes())
    assert seqs(feed) == [1]                         # after a reset at seq 0, seq 0 is old


def test_the_frame_feed_starts_a_new_run_at_the_servers_current_frame() -> None:
    info, frames = run_frames(3)
    following, inbox = Following(info), Inbox()
    answers: list[Frame | None] = [None, of_run(frames[2], "new")]
    feed = FrameFeed(inbox, following.check, lambda: answers.pop(0))
    inbox.put(frames[1].to_bytes())
    assert feed.end_run() == []
    following.switch("new")
    feed.start_run([])                               # no answer yet: asked again on poll
    assert answers and seqs(feed) == [2] and not answers
    assert following.rejected["foreign_run"] == 1    # the old run's frame left in the inbox


def test_the_monitor_feed_refills_a_gap_and_keeps_a_put_back_frame() -> None:
    info, frames = run_frames(6)
    following, inbox = Following(info), Inbox(8, None)
    asked = []

    def fetch(start: int, stop: int | None) -> Refill:
        asked.append((start, stop))
        return Refill([f for f in frames if f.seq is not None and f.seq >= start
                       and (stop is None or f.seq <= stop)], None)
    feed = MonitorFeed(inbox, following.check, GapFiller(info.run, fetch))
    for i in (0, 1, 4):
        inbox.put(frames[i].to_bytes())
    assert seqs(feed) == [0, 1, 2, 3, 4] and asked == [(2, 3)]
    feed.put_back(frames[4])
    assert seqs(feed) == [4]


def test_the_monitor_feed_finishes_the_old_run_before_following_the_new_one() -> None:
    info, frames = run_frames(3)
    following, inbox = Following(info), Inbox(8, None)
    feed = MonitorFeed(inbox, following.check,
                       GapFiller(info.run, lambda start, stop: None))
    inbox.put(frames[0].to_bytes())
    assert seqs(feed) == [0]
    inbox.put(frames[1].to_bytes())
    inbox.put(of_run(frames[0], "new").to_bytes())
    stash = feed.end_run()                           # the old run's seq 1 goes to the filler
    assert [(f.run, f.seq) for f in stash] == [("new", 0)]
    following.switch("new")
    feed.start_run(stash)
    assert [(f.run, f.seq) for f in iter(lambda: feed.poll(0.0), None)] == [(info.run, 1),
                                                                          ("new", 0)]
