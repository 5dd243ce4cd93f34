"""An evaluation report that keeps the server's runs apart and says what the stream lost.

A server restart starts a new run (docs/protocol.md): the evaluator's report then holds one
summary per run (``runs``, in the order they were followed), the episodes a restart or a
loss cut short (``interrupted``, never counted as finished; both built by
:meth:`~agents.evaluation.episode_log.EpisodeLog.report`), and the observer's account of the
stream (``lost_frames``, ``lost_ranges``, ``frames_before_join``, ``rejected``). Its
Markdown table has one row per run when there was more than one, each marked with its run id
and the episodes interrupted in it, then the total.
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

from agents.evaluation.metrics import markdown_table

KEPT_LOST_RANGES = 100
"""Lost ranges listed in a report (the total is always exact)."""


def add_stream_account(report: dict[str, Any], lost_frames: int, lost_ranges: list[Any],
                       before_join: int, rejected: dict[str, int]) -> None:
    """Add what the frame stream lost and refused to ``report``."""
    report["lost_frames"] = lost_frames
    report["lost_ranges"] = [asdict(r) for r in lost_ranges[:KEPT_LOST_RANGES]]
    report["frames_before_join"] = before_join
    report["rejected"] = dict(rejected)


def runs_table(report: dict[str, Any], label: str) -> str:
    """The Markdown table of ``report``: one row, or one row per run and the total."""
    total = markdown_table(report, label)
    runs = report.get("runs") or []
    if len(runs) <= 1:
        return total
    lines = total.splitlines()
    rows = []
    for run in runs:
        if not run["episodes"]:
            rows.append(f"| {label}, run {run['run']} ({run['interrupted']} interrupted) | 0 "
                        "| - | - | - | - | - |")
            continue
        row = markdown_table(run, f"{label}, run {run['run']} ({run['interrupted']} "
                                  "interrupted)").splitlines()[-1]
        rows.append(row)
    return "\n".join([*lines[:2], *rows, lines[2].replace(f"| {label} |",
                                                          f"| {label}, all runs |", 1)])
