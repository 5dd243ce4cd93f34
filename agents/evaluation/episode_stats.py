"""Running totals of finished episodes: a report's means, 95 % intervals and success rate in
constant memory, however many episodes there are.

Every metric of an :class:`~agents.evaluation.metrics.EpisodeRecord` is an integer, so the totals
are exact (Python integers never round): per metric the count, the sum and the sum of
squares. The mean is the sum over the count, the very float the mean of the values gives
(``np.mean`` of integers sums them exactly below 2**53 and divides once); so is the success
rate. The interval's standard deviation comes from the exact variance, correctly rounded;
``np.std(values, ddof=1)`` (float arithmetic over the values) can differ from it in the last
bits, which is why :class:`~agents.evaluation.episode_log.EpisodeLog` computes from the records
themselves while it still holds them all.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

from agents.evaluation.metrics import METRICS, EpisodeRecord


@dataclass
class Moments:
    """Exact count, sum and sum of squares of one integer metric."""

    count: int = 0
    """Values added."""
    total: int = 0
    """Their sum."""
    squares: int = 0
    """The sum of their squares."""

    def add(self, value: int) -> None:
        """Account for one value."""
        self.count += 1
        self.total += value
        self.squares += value * value

    def mean_and_interval(self) -> tuple[float, float]:
        """Mean and the half-width of a normal 95 % interval (NaN, NaN for no value; 0 for
        one), as :func:`~agents.evaluation.metrics.summarise` defines them."""
        n = self.count
        if not n:
            return math.nan, math.nan
        mean = self.total / n
        if n < 2:
            return mean, 0.0
        variance = Fraction(n * self.squares - self.total * self.total, n * (n - 1))
        return mean, 1.96 * math.sqrt(variance) / math.sqrt(n)


class EpisodeStats:
    """Totals over any number of :class:`EpisodeRecord` s, in constant memory."""

    def __init__(self) -> None:
        self.count = 0
        """Episodes added."""
        self.successes = 0
        """Of which successful."""
        self.moments = {attr: Moments() for _, attr in METRICS}
        """Moments of each metric, by record attribute."""

    def add(self, record: EpisodeRecord) -> None:
        """Account for one finished episode."""
        self.count += 1
        self.successes += bool(record.success)
        for attr, moments in self.moments.items():
            moments.add(int(getattr(record, attr)))

    def summary(self) -> dict[str, Any]:
        """The keys of :func:`~agents.evaluation.metrics.summarise` but ``per_episode``, in its
        order: ``episodes``, each metric's mean and ``_ci95``, ``success_rate``."""
        out: dict[str, Any] = {"episodes": self.count}
        for key, attr in METRICS:
            out[key], out[f"{key}_ci95"] = self.moments[attr].mean_and_interval()
        out["success_rate"] = self.successes / self.count if self.count else math.nan
        return out
