"""Progress accounting of a trainer: finished episodes, their returns, rates.

Episodes are those :class:`~agents.evaluation.metrics.EpisodeTracker` closes (fully seen ones); an
episode's return is the sum over its steps of the reward averaged over agents. Means are over
the last ``window`` episodes.
"""

from __future__ import annotations

import time
from collections import deque
from typing import Any

import numpy as np

from acs_bridge.messages import Frame
from agents.evaluation.metrics import EpisodeTracker


class TrainStats:
    """Feeds on frames; :meth:`snapshot` gives the numbers of a progress line."""

    def __init__(self, n_worlds: int, n_targets: int, window: int = 100,
                 episodes: int = 0) -> None:
        self.tracker = EpisodeTracker(n_targets)
        self.episodes = episodes
        """Finished episodes, including those of the runs this one resumed."""
        self.interrupted = 0
        """Episodes cut by a server restart or by frames lost for good (not counted)."""
        self._returns = np.zeros(n_worlds)
        self._recent: deque[tuple[float, int, int]] = deque(maxlen=window)
        self._last = (time.monotonic(), 0)

    def add(self, frame: Frame) -> None:
        """Account for one frame."""
        s = frame.state
        if self._returns.shape[0] != s.reward.shape[0]:
            self._returns = np.zeros(s.reward.shape[0])
        self._returns[np.asarray(s.reset, bool)] = 0.0
        self._returns += np.asarray(s.reward, np.float64).mean(axis=1)
        for record in self.tracker.add(frame):
            self._recent.append((float(self._returns[record.world]), record.arrivals,
                                 record.detections))
            self.episodes += 1
        self.interrupted += len(self.tracker.interrupted)
        for kept in (self.tracker.records, self.tracker.record_runs, self.tracker.interrupted):
            kept.clear()   # keep memory flat over long runs

    def snapshot(self, updates: int) -> dict[str, Any]:
        """Episodes, recent means and updates/s since the previous snapshot."""
        now = time.monotonic()
        then, before = self._last
        self._last = (now, updates)
        recent = np.array(self._recent, dtype=np.float64).reshape(-1, 3)
        means = recent.mean(axis=0) if len(recent) else np.full(3, np.nan)
        return {"episodes": self.episodes, "mean_reward": _num(means[0]),
                "arrivals": _num(means[1]), "detections": _num(means[2]),
                "updates_per_s": round((updates - before) / max(now - then, 1e-9), 2)}


def _num(value: float) -> float | None:
    """JSON-friendly: None for NaN, else rounded."""
    return None if not np.isfinite(value) else round(float(value), 4)
