"""``acs-evaluator``: a subscriber that reports episode metrics of a running simulation.

    acs-evaluator --sim default --episodes 100 --out runs/eval.json

It only listens to frames, so it can watch any agent fly any engine. It is an observer
(:class:`~acs_bridge.client.Client` with ``observer=True``): it follows the lossy ``monitor``
key, so stopping it never slows the simulation, and refills what it missed from the server's
history, from the run's first frame on, as far back as the history holds (an episode in
progress when it subscribed is evaluated whole); whatever could not be recovered is reported
(``lost_frames``). It counts the episodes that end after it started (after the server's
latest frame when it connected): episodes the history holds that had already ended were
flown before it, perhaps by another policy, and are only counted in ``ended_before_start``;
``--from-history`` counts them too. A server restart closes the episodes in progress as
interrupted (never counted) and the report keeps runs apart (``runs``; one table row per run).
It prints a line per finished episode, and at the end (episodes reached, Ctrl-C, SIGTERM or
an idle server) the totals as a Markdown table; ``--out`` writes the report atomically,
before anything is printed (a launcher gone from the other end of stdout cannot lose it).

Its memory is bounded however long it runs (:mod:`agents.evaluation.episode_log`): the totals
count every finished episode, the report lists the first ``--keep-episodes`` of them
(``per_episode``; ``per_episode_left_out`` counts the rest), and ``--episodes-jsonl FILE``
streams every one as a JSON line (grown as ``FILE.partial``, flushed as episodes finish,
renamed to ``FILE`` at the end, before the report is written). Every few seconds it hands
the C heap's free memory back to the system (:mod:`launch.heap`), so the frames of a backlog
(it fell behind and caught up) do not stay resident.

The report says whether the evaluation is ``complete`` (:mod:`agents.evaluation.completeness`).
Exit status 1 when no episode finished (then no report is written: there is nothing to
report) or when fewer than ``--episodes`` finished because the frames stopped coming; 0 when
the episodes were reached or a signal stopped it after at least one; 2 when it cannot start.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import TextIO

from acs_bridge.client import Client, GatewayError, IncompatibleRunError
from acs_bridge.lifecycle import stop_on_signals
from acs_bridge.zenoh_config import zenoh_options
from agents.evaluation.completeness import exit_status, mark_completeness, stop_reason
from agents.evaluation.episode_log import DEFAULT_KEPT_EPISODES, EpisodeLog
from agents.evaluation.metrics import EpisodeTracker
from agents.evaluation.runs import add_stream_account, runs_table
from launch.atomic import partial_path, replace_atomic, write_json_atomic
from launch.cli import (
    add_connect_timeout,
    add_connection,
    add_idle_timeout,
    add_log_level,
    add_out,
    add_progress_every,
    add_sim,
    command_parser,
    idle_limit,
    non_negative_int,
    positive_int,
)
from launch.connect import connect
from launch.heap import HeapRelease
from launch.logs import setup_logging
from launch.output import say
from launch.output_claim import run_claiming
from launch.stack import EVALUATOR, READY_LINES

log = logging.getLogger("acs.evaluator")

READY_LINE = READY_LINES[EVALUATOR]
"""Printed on stdout once subscribed, so launchers can start the agent after it."""


def start_point(client: Client) -> tuple[str, int] | None:
    """``(run, tick)`` of the server's latest frame now: episodes ending later count (None:
    the server has no frame to give, so every episode counts)."""
    try:
        frame = client.fetch_latest()
    except GatewayError:
        return None
    return frame.run, frame.tick


class Progress:
    """A line on stderr every ``every_s`` seconds (never for None) saying how far it is."""

    def __init__(self, every_s: float | None, episodes: int | None) -> None:
        self.every_s = every_s
        self.episodes = episodes
        self._next = time.monotonic() + (every_s or 0.0)

    def maybe(self, book: EpisodeLog) -> None:
        """Print the line if it is time."""
        if self.every_s is None or time.monotonic() < self._next:
            return
        self._next = time.monotonic() + self.every_s
        of = "" if self.episodes is None else f" of {self.episodes}"
        text = f"acs-evaluator: {book.episodes}{of} episodes"
        if book.episodes:
            totals = book.total.summary()
            text += (f" (success {100 * totals['success_rate']:.1f} %, "
                     f"{totals['steps_per_episode']:.1f} steps per episode)")
        say(text, sys.stderr)


def evaluate(client: Client, episodes: int | None, stop: threading.Event,
             idle_timeout_s: float | None, book: EpisodeLog | None = None,
             counts_after: tuple[str, int] | None = None,
             progress_s: float | None = None) -> EpisodeLog:
    """Collect episodes from the frame stream into ``book`` (a new :class:`EpisodeLog` if
    None) until a limit, a stop, or silence; return it. Episodes ending by ``counts_after``
    (``(run, tick)``) are not counted; with ``progress_s``, a progress line that often."""
    book = EpisodeLog() if book is None else book
    tracker = EpisodeTracker(client.info.engine.n_targets, counts_after)
    heap = HeapRelease()
    progress = Progress(progress_s, episodes)
    last_frame = time.monotonic()
    while not stop.is_set() and (episodes is None or book.episodes < episodes):
        heap.maybe()
        progress.maybe(book)
        try:
            frame = client.next_frame(timeout_s=0.25)
        except IncompatibleRunError as exc:
            log.error("%s", exc)
            break
        if frame is None:
            if idle_timeout_s is not None and time.monotonic() - last_frame >= idle_timeout_s:
                log.info("no frame for %.0fs; stopping", idle_timeout_s)
                break
            continue
        last_frame = time.monotonic()
        tracker.add(frame)
        for record in book.take(tracker):
            log.info("episode %d (world %d): %d steps, %d arrivals, %d detected, %s",
                     book.episodes, record.world, record.steps, record.arrivals,
                     record.detections, record.reason)
    return book


@contextlib.contextmanager
def episode_stream(path: Path | None) -> Iterator[TextIO | None]:
    """The JSON-lines file of every finished episode (None without ``path``): written as
    ``path.partial`` and renamed to ``path`` when the evaluation ends (episodes reached, a
    signal, silence; a crashed or killed evaluator leaves only the partial, its lines whole
    up to the last flush)."""
    if path is None:
        yield None
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    with partial_path(path).open("w", encoding="utf-8") as out:
        yield out
    replace_atomic(partial_path(path), path)


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface of ``acs-evaluator``."""
    p = command_parser("acs-evaluator", __doc__)
    add_sim(p, "the simulation to watch")
    add_connection(p)
    add_connect_timeout(p)
    p.add_argument("--episodes", type=positive_int, default=None,
                   help="stop after this many finished episodes")
    add_out(p, "the JSON report")
    p.add_argument("--keep-episodes", type=non_negative_int, default=DEFAULT_KEPT_EPISODES,
                   help="finished episodes listed in the report's per_episode (the totals "
                   "count every one; per_episode_left_out counts those not listed)")
    p.add_argument("--episodes-jsonl", type=Path, default=None, metavar="FILE",
                   help="also write every finished episode to FILE, one JSON line each")
    p.add_argument("--label", default=None, help="row label of the Markdown table")
    add_progress_every(p, 0.0, "episodes done; a line per episode at --log-level INFO")
    p.add_argument("--from-history", action="store_true",
                   help="also count the episodes that had ended before it started, as far "
                   "back as the server's history holds (default: only those that end after)")
    add_idle_timeout(p, 60.0, "no frame has come")
    add_log_level(p)
    return p


def unwritable(path: Path) -> str | None:
    """Why a file cannot be written at ``path`` (checked before hours of evaluation), or None;
    makes its folder, as the atomic write at the end would."""
    folder = path.parent
    if path.is_dir():
        return "is a folder"
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return f"cannot make its folder ({exc.strerror or exc})"
    if not os.access(folder, os.W_OK):
        return f"folder {folder} is not writable"
    return None


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``acs-evaluator``."""
    args = build_parser().parse_args(argv)
    for flag, path in (("--out", args.out), ("--episodes-jsonl", args.episodes_jsonl)):
        if path is not None and (problem := unwritable(path)) is not None:
            print(f"acs-evaluator: error: {flag} {path}: {problem}", file=sys.stderr)
            return 2
    setup_logging(args)
    return run_claiming("acs-evaluator", [args.out, args.episodes_jsonl],
                        lambda: evaluate_and_report(args))


def evaluate_and_report(args: argparse.Namespace) -> int:
    """Connect, count the episodes, write the report; the exit status."""
    client = connect("acs-evaluator", sim=args.sim, connect=args.connect,
                     agent="evaluator", timeout_s=args.connect_timeout, commands=False,
                     observer=True, zenoh_options=zenoh_options(args))
    stop = stop_on_signals()
    with client, episode_stream(args.episodes_jsonl) as stream:
        counts_after = None if args.from_history else start_point(client)
        say(READY_LINE)
        book = evaluate(client, args.episodes, stop, idle_limit(args.idle_timeout),
                        EpisodeLog(args.keep_episodes, stream), counts_after,
                        args.progress_every or None)
        info = client.info
        account = (client.lost_frames, client.lost, client.before_join,
                   client.rejected.as_dict())
        runs = list(client.runs)
    report = book.report(runs)
    report.update(sim=args.sim, scenario=info.engine.scenario, agents=info.engine.n_agents,
                  engine=info.engine.engine)
    add_stream_account(report, *account)
    stopped = stop_reason(book.episodes, args.episodes, stop.is_set())
    mark_completeness(report, args.episodes, stopped, args.idle_timeout)
    return finish(report, args)


def finish(report: dict, args: argparse.Namespace) -> int:
    """Write the report (before printing anything, so a dead stdout cannot lose it), print the
    table, and return the exit status (:mod:`agents.evaluation.completeness`)."""
    if not report["episodes"]:
        say(f"acs-evaluator: error: no episode evaluated ({report['incomplete_reason']}); "
            "no report written", sys.stderr)
        return 1
    if args.out is not None:
        write_json_atomic(args.out, report)
    label = args.label or f"{report['scenario']}, {report['agents']} agents"
    say(runs_table(report, label))
    if report.get("lost_frames"):
        say(f"acs-evaluator: warning: {report['lost_frames']} frames were lost for good "
            f"(ranges in the report); episodes cut by them are not counted", sys.stderr)
    if not report["complete"]:
        say(f"acs-evaluator: {'warning' if exit_status(report) == 0 else 'error'}: "
            f"incomplete evaluation: {report['incomplete_reason']}", sys.stderr)
    return exit_status(report)


EXIT_CODES = {0: "the episodes asked for were evaluated, or a signal stopped it after one",
              1: "no episode finished, or fewer than --episodes before the frames stopped",
              2: "could not start: bad flags, an unwritable --out or one another live run writes, "
                 "no server",
              130: "interrupted (Ctrl-C) while connecting"}
"""What each exit status of ``acs-evaluator`` means."""


if __name__ == "__main__":
    sys.exit(main())
