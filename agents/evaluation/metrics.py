"""Episode metrics from the frame stream alone (the paper's Table 1 and a little more).

Per finished episode: steps, arrivals (targets found), UAVs detected (distinct UAVs that were
inside a radar's range at least once), collisions (pairs entering contact) and success (every
target found and no UAV detected). Episodes whose start was not seen (joined mid-episode) are
not counted, so a late subscriber never reports a truncated episode as a short one.

Frames carry their run (new on every server start) and ``seq`` (+1 per frame). When the run
changes (the server restarted) or ``seq`` skips (frames lost for good), every episode in
progress is closed as an :class:`InterruptedEpisode` (``cause`` ``new_run`` or
``lost_frames``): it is reported, never counted as a finished episode. Each finished
episode's run is in :attr:`EpisodeTracker.record_runs`.

``counts_after=(run, tick)`` counts only the episodes that end after that tick of that run
(an evaluator's start: frames up to it came from the server's history, flown before it
started, perhaps by another policy); those that ended before are only counted in
:attr:`EpisodeTracker.ended_before_start`. Episodes of later runs all count.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from acs_bridge.events import EventKind
from acs_bridge.messages import Frame


@dataclass(frozen=True)
class EpisodeRecord:
    """What one finished episode amounted to."""

    world: int
    """World index within the server's K worlds."""
    episode: int
    """The world's episode counter."""
    steps: int
    """Steps taken."""
    arrivals: int
    """Targets found."""
    detections: int
    """Distinct UAVs detected at least once."""
    collisions: int
    """Collision events (a pair entering contact)."""
    success: bool
    """Every target found and no UAV detected."""
    reason: str
    """``terminated`` or ``truncated``."""


@dataclass(frozen=True)
class InterruptedEpisode:
    """An episode whose end was never seen: the server restarted, or its frames were lost."""

    run: str
    """The run it belonged to."""
    world: int
    """World index."""
    episode: int
    """The world's episode counter."""
    steps_seen: int
    """Steps it had taken at the last frame seen."""
    cause: str
    """``new_run`` (the server restarted) or ``lost_frames``."""


class EpisodeTracker:
    """Feeds on frames and collects an :class:`EpisodeRecord` per finished episode."""

    def __init__(self, n_targets: int, counts_after: tuple[str, int] | None = None) -> None:
        self.n_targets = n_targets
        self.counts_after = counts_after
        """``(run, tick)``: episodes of ``run`` ending at ``tick`` or before are not counted."""
        self.ended_before_start = 0
        """Finished episodes not counted because they ended by :attr:`counts_after`."""
        self.records: list[EpisodeRecord] = []
        self.record_runs: list[str] = []
        """The run of each of :attr:`records`."""
        self.interrupted: list[InterruptedEpisode] = []
        """Episodes closed without their end (never counted in :attr:`records`)."""
        self._seen_start: dict[int, int] = {}
        self._collisions: dict[int, int] = {}
        self._last: Frame | None = None

    def _check_continuity(self, frame: Frame) -> None:
        """Close the open episodes as interrupted if ``frame`` does not follow the last one."""
        last, self._last = self._last, frame
        if last is None:
            return
        if frame.run != last.run:
            cause = "new_run"
        elif frame.seq is not None and last.seq is not None and frame.seq != last.seq + 1:
            cause = "lost_frames"
        else:
            return
        steps = last.state.episode_step
        for world, episode in sorted(self._seen_start.items()):
            self.interrupted.append(InterruptedEpisode(last.run, world, episode,
                                                       int(steps[world]), cause))
        self._seen_start.clear()
        self._collisions.clear()

    def add(self, frame: Frame) -> list[EpisodeRecord]:
        """Account for one frame; return the episodes it finished."""
        self._check_continuity(frame)
        state = frame.state
        for world in np.flatnonzero(state.episode_step == 0):
            self._seen_start[int(world)] = int(state.episode[world])
            self._collisions[int(world)] = 0
        finished = []
        for event in state.events:
            world = event["world"]
            if event["kind"] == EventKind.COLLISION and world in self._collisions:
                self._collisions[world] += 1
            elif event["kind"] == EventKind.EPISODE_END:
                episode = int(state.episode[world])
                if self._seen_start.get(world) != episode:
                    continue  # started before we joined
                record = self._close(world, episode, event)
                if self._before_start(frame):
                    self.ended_before_start += 1
                else:
                    finished.append(record)
        self.records.extend(finished)
        self.record_runs.extend([frame.run] * len(finished))
        return finished

    def _before_start(self, frame: Frame) -> bool:
        """Whether ``frame`` is at or before :attr:`counts_after`."""
        return (self.counts_after is not None and frame.run == self.counts_after[0]
                and frame.tick <= self.counts_after[1])

    def _close(self, world: int, episode: int, event: dict[str, Any]) -> EpisodeRecord:
        arrivals, detected = int(event["arrivals"]), int(event["detected_uavs"])
        del self._seen_start[world]
        return EpisodeRecord(world=world, episode=episode, steps=int(event["steps"]),
                             arrivals=arrivals, detections=detected,
                             collisions=self._collisions.pop(world, 0),
                             success=arrivals == self.n_targets and detected == 0,
                             reason=event["reason"])


def _mean_and_interval(values: list[float]) -> tuple[float, float]:
    """Mean and the half-width of a normal 95% interval (0 for fewer than 2 values)."""
    if not values:
        return math.nan, math.nan
    mean = float(np.mean(values))
    if len(values) < 2:
        return mean, 0.0
    return mean, float(1.96 * np.std(values, ddof=1) / math.sqrt(len(values)))


METRICS = (("steps_per_episode", "steps"), ("arrivals_per_episode", "arrivals"),
           ("detections_per_episode", "detections"), ("collisions_per_episode", "collisions"))
"""(report key, :class:`EpisodeRecord` attribute) of each per-episode metric, in report order."""


def summarise(records: list[EpisodeRecord]) -> dict[str, Any]:
    """The JSON report: totals with 95% intervals, and every episode (an evaluator that runs
    without an episode limit uses :class:`~agents.evaluation.episode_log.EpisodeLog` instead,
    whose report has the same keys and, while it holds every record, the same numbers)."""
    report: dict[str, Any] = {"episodes": len(records)}
    for key, attr in METRICS:
        mean, half = _mean_and_interval([getattr(r, attr) for r in records])
        report[key] = mean
        report[f"{key}_ci95"] = half
    report["success_rate"] = (float(np.mean([r.success for r in records])) if records
                              else math.nan)
    report["per_episode"] = [asdict(r) for r in records]
    return report


def markdown_table(report: dict[str, Any], label: str) -> str:
    """A Markdown table laid out like the paper's Table 1, for one run."""
    def cell(key: str) -> str:
        return f"{report[key]:.2f} ± {report[key + '_ci95']:.2f}"

    return "\n".join([
        "| run | episodes | steps per episode | arrivals per episode | UAVs detected per "
        "episode | collisions per episode | success rate |",
        "|---|---|---|---|---|---|---|",
        f"| {label} | {report['episodes']} | {cell('steps_per_episode')} | "
        f"{cell('arrivals_per_episode')} | {cell('detections_per_episode')} | "
        f"{cell('collisions_per_episode')} | {report['success_rate']:.1%} |",
    ])
