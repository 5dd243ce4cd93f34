"""Whether an evaluation did its job: a report says so, and the evaluator's exit status agrees.

An evaluator stops for one of three reasons (:func:`stop_reason`): it has the episodes it was
asked for (``episodes``), it was told to stop (``signal``: SIGINT/SIGTERM), or the frames
stopped coming (``idle``). :func:`mark_completeness` adds to the report

- ``episodes_requested``: ``--episodes`` (None: as many as came);
- ``stopped``: the reason above;
- ``complete``: at least one episode, and as many as requested (any number when none was);
- ``incomplete_reason``: why not, when not complete.

:func:`exit_status` is 0 when at least one episode was evaluated and the evaluation is
complete or was stopped by a signal (the user asked for the stop), 1 otherwise: no episode,
or fewer than requested because the simulation went silent.
"""

from __future__ import annotations

from typing import Any

STOPPED_EPISODES = "episodes"
"""Stopped with the requested episodes."""
STOPPED_SIGNAL = "signal"
"""Stopped by SIGINT or SIGTERM."""
STOPPED_IDLE = "idle"
"""Stopped because no frame came for the idle timeout."""


def stop_reason(episodes: int, requested: int | None, signalled: bool) -> str:
    """Why an evaluation of ``episodes`` finished episodes ended (see the module doc)."""
    if requested is not None and episodes >= requested:
        return STOPPED_EPISODES
    return STOPPED_SIGNAL if signalled else STOPPED_IDLE


def mark_completeness(report: dict[str, Any], requested: int | None, stopped: str,
                      idle_timeout_s: float) -> None:
    """Add ``episodes_requested``, ``stopped``, ``complete`` (and ``incomplete_reason``) to
    ``report``, a :func:`~agents.evaluation.metrics.summarise` report."""
    episodes = int(report["episodes"])
    report["episodes_requested"] = requested
    report["stopped"] = stopped
    report["complete"] = episodes > 0 and (requested is None or episodes >= requested)
    if report["complete"]:
        return
    why = {STOPPED_SIGNAL: "stopped by a signal",
           STOPPED_IDLE: f"no frame for {idle_timeout_s:g}s"}.get(stopped, stopped)
    wanted = "" if requested is None else f" of {requested} requested"
    report["incomplete_reason"] = f"{episodes} episodes{wanted} finished; {why}"


def exit_status(report: dict[str, Any]) -> int:
    """The evaluator's exit status for a marked report (see the module doc)."""
    if not report["episodes"]:
        return 1
    return 0 if report["complete"] or report["stopped"] == STOPPED_SIGNAL else 1
