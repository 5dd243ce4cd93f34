"""What the episode pictures record of an episode: every UAV's track, the layout, the
detections and arrivals, and the evaluator's outcome (flown by ``study.episode_pictures``,
drawn by ``study.episode_drawing``)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from agents.evaluation.metrics import EpisodeRecord


@dataclass(frozen=True)
class Sighting:
    """Something that happened to one UAV on one step: a detection or an arrival."""

    step: int
    """Episode step (the index of the track point where it happened)."""
    uav: int
    """UAV index."""
    other: int
    """The radar (detection) or target (arrival) index."""


@dataclass
class EpisodeTrack:
    """One world's episode from its start: layout, tracks, detections, arrivals, outcome."""

    world: int
    """World index (its first episode is the one recorded)."""
    radars: np.ndarray
    """(R, 3) radar positions, ENU metres."""
    ranges: np.ndarray
    """(R,) radar detection ranges, metres."""
    targets: np.ndarray
    """(T, 3) target positions, ENU metres."""
    tracks: list[np.ndarray]
    """Per step from the start, the (N, 3) UAV positions, ENU metres (see :attr:`track`)."""
    found: np.ndarray
    """(T,) which targets were found by the last recorded step."""
    detections: list[Sighting] = field(default_factory=list)
    """Every time a UAV entered a radar's range."""
    arrivals: list[Sighting] = field(default_factory=list)
    """Every target found, with the UAV credited."""
    outcome: EpisodeRecord | None = None
    """The evaluator's record of the episode; None while it runs (or when cut short)."""

    @property
    def track(self) -> np.ndarray:
        """(S + 1, N, 3) UAV positions: the start, then after each step."""
        return np.stack(self.tracks)

    @property
    def steps(self) -> int:
        """Steps recorded."""
        return len(self.tracks) - 1

    def first_detection(self, uav: int) -> Sighting | None:
        """Where ``uav`` was first detected, or None if it never was."""
        return next((s for s in self.detections if s.uav == uav), None)
