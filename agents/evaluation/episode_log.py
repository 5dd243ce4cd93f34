"""An evaluation's episodes in bounded memory: totals over all of them, the first records
verbatim, and optionally every record streamed to a JSON-lines file.

An evaluator without ``--episodes`` runs as long as the simulation does (a K = 256 server
finishes hundreds of episodes a second), so it cannot keep every record for its report (that
grew it ~5.5 MB/min). :class:`EpisodeLog` keeps instead

- running totals (:class:`~agents.evaluation.episode_stats.EpisodeStats`) over every finished
  episode, and per run: ``episodes``, the means, intervals and success rate count them all;
- the first ``keep`` finished episodes as records (the report's ``per_episode``;
  ``per_episode_left_out`` counts the others) and the first :data:`KEPT_INTERRUPTED`
  interrupted ones (``interrupted``; ``interrupted_left_out`` counts the others; the per-run
  ``interrupted`` counts are exact);
- with a ``stream``, every finished episode as one JSON line (``run`` and the record's
  fields), written as it finishes and flushed at every :meth:`EpisodeLog.take`, never held.

While it holds every finished episode (a bounded evaluation, ``--episodes`` at most
``keep``), its numbers are computed from the records exactly as
:func:`~agents.evaluation.metrics.summarise` computes them, bit for bit; beyond that, from the
running totals (the same episodes count, means and success rate; intervals equal to float
rounding, see :mod:`agents.evaluation.episode_stats`).
"""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import asdict
from typing import Any, TextIO

from agents.evaluation.episode_stats import EpisodeStats
from agents.evaluation.metrics import EpisodeRecord, EpisodeTracker, InterruptedEpisode, summarise

DEFAULT_KEPT_EPISODES = 10_000
"""Finished episodes listed in a report by default (about 1.2 MB of JSON)."""
KEPT_INTERRUPTED = 1_000
"""Interrupted episodes listed in a report (a restart of a K-world server interrupts K)."""


class EpisodeLog:
    """Every episode an evaluation saw, in memory bounded by ``keep`` (see the module doc)."""

    def __init__(self, keep: int = DEFAULT_KEPT_EPISODES, stream: TextIO | None = None
                 ) -> None:
        if keep < 0:
            raise ValueError(f"episodes kept must be at least 0, got {keep}")
        self.keep = keep
        """Finished episodes kept as records."""
        self.stream = stream
        """Where every finished episode goes as a JSON line (None: nowhere)."""
        self.total = EpisodeStats()
        """Totals over every finished episode."""
        self.per_run: dict[str, EpisodeStats] = {}
        """Totals per run id."""
        self.kept: list[tuple[str, EpisodeRecord]] = []
        """(run, record) of the first ``keep`` finished episodes."""
        self.interrupted: list[InterruptedEpisode] = []
        """The first :data:`KEPT_INTERRUPTED` interrupted episodes."""
        self.interrupted_per_run: Counter[str] = Counter()
        """Interrupted episodes per run id (every one)."""
        self.ended_before_start = 0
        """Finished episodes left out because they ended before the evaluation started
        (:attr:`~agents.evaluation.metrics.EpisodeTracker.ended_before_start`)."""

    @property
    def episodes(self) -> int:
        """Finished episodes, kept or not."""
        return self.total.count

    def add(self, record: EpisodeRecord, run: str) -> None:
        """Account for one finished episode of run ``run``."""
        self.total.add(record)
        self.per_run.setdefault(run, EpisodeStats()).add(record)
        if len(self.kept) < self.keep:
            self.kept.append((run, record))
        if self.stream is not None:
            self.stream.write(json.dumps({"run": run, **asdict(record)}) + "\n")

    def add_interrupted(self, episode: InterruptedEpisode) -> None:
        """Account for one episode closed without its end."""
        self.interrupted_per_run[episode.run] += 1
        if len(self.interrupted) < KEPT_INTERRUPTED:
            self.interrupted.append(episode)

    def take(self, tracker: EpisodeTracker) -> list[EpisodeRecord]:
        """Move what ``tracker`` collected since the last call into the log (emptying its
        lists, so it holds nothing over a long run); return the episodes it finished."""
        finished = list(tracker.records)
        for record, run in zip(tracker.records, tracker.record_runs, strict=True):
            self.add(record, run)
        for episode in tracker.interrupted:
            self.add_interrupted(episode)
        self.ended_before_start = tracker.ended_before_start
        for kept in (tracker.records, tracker.record_runs, tracker.interrupted):
            kept.clear()
        if finished and self.stream is not None:
            self.stream.flush()
        return finished

    def summary(self, run: str | None = None) -> dict[str, Any]:
        """The keys of :func:`~agents.evaluation.metrics.summarise` but ``per_episode``, over every
        finished episode or over run ``run``'s."""
        stats = self.total if run is None else self.per_run.get(run, EpisodeStats())
        records = [r for rr, r in self.kept if run is None or rr == run]
        if len(records) < stats.count:
            return stats.summary()
        out = summarise(records)
        del out["per_episode"]
        return out

    def report(self, runs: list[str]) -> dict[str, Any]:
        """The episode part of an evaluation report: :meth:`summary`, ``per_episode`` (and
        ``per_episode_left_out``), ``runs`` (a summary and the interrupted count per run id
        in ``runs``, in order), ``interrupted`` (and ``interrupted_left_out``),
        ``ended_before_start``."""
        report = self.summary()
        report["per_episode"] = [asdict(r) for _, r in self.kept]
        report["per_episode_left_out"] = self.episodes - len(self.kept)
        report["runs"] = [{"run": run, **self.summary(run),
                           "interrupted": self.interrupted_per_run[run]}
                          for run in dict.fromkeys(runs)]
        report["interrupted"] = [asdict(i) for i in self.interrupted]
        report["interrupted_left_out"] = (sum(self.interrupted_per_run.values())
                                          - len(self.interrupted))
        report["ended_before_start"] = self.ended_before_start
        return report
