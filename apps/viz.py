"""``acs-viz``: draw a running simulation in Rerun, live or into a recording.

    acs-viz --sim default                          # record to runs/default-<time>.rrd
    acs-viz --out runs/battle.rrd --episodes 1     # one episode, then exit
    acs-viz --viewer                               # stream to a viewer (rerun) on this host
    acs-viz --spawn --out runs/battle.rrd          # start a viewer, and also record
    acs-viz --connect tcp/sim-host:7447            # the server's Zenoh endpoint, as everywhere

The visualiser subscribes to the lossy ``monitor`` frames, so it never slows the server; it
joins a running episode at the latest frame. Ctrl-C (SIGINT) or SIGTERM flushes and closes
the recording, which stays complete and readable (``acs-replay --verify`` passes). The file
grows as ``NAME.rrd.partial`` and is renamed to ``NAME.rrd`` once closed, so a file under
the asked name is always a finished recording (a killed visualiser leaves only the partial).

Every file ends with Rerun's RRD footer (``rerun rrd verify`` checks it): an index of every
chunk, which the SDK keeps in memory until the file is closed. So that a visualiser left
running stays bounded, a recording is cut into parts of ``--part-frames`` frames: once a part
is full it is closed (with its footer) and renamed, and recording goes on into
``NAME.2.rrd``, ``NAME.3.rrd``... along the same timeline (each part carries the static scene
and the current layout again, and all parts share one recording id, so ``acs-replay NAME.rrd``
opens them together as one recording). ``--no-footer`` writes one file without a footer
and without parts (a valid RRD that ``rerun rrd verify --check-footers false`` accepts).

A restarted server is a new run: its frames never join the old run's timeline. The recording
of the old run is closed (and renamed), and the new run goes to ``NAME-<run>.rrd`` (a new
recording in the viewer), named in the log; the final line lists every file written.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import threading
import time
from pathlib import Path

import rerun as rr

from acs_bridge.errors import IncompatibleRunError
from acs_bridge.lifecycle import stop_on_signals
from acs_bridge.session import RouterUnreachableError
from acs_bridge.zenoh_config import zenoh_options
from agents.viz.analytics import disable_rerun_analytics
from agents.viz.blueprint import build_blueprint
from agents.viz.feed import DEFAULT_CAPACITY, FeedTimeoutError, MonitorFeed, ring_capacity
from agents.viz.logger import RerunLogger
from agents.viz.parts import part_path
from agents.viz.recorder import (
    BATCH_BUDGET_BYTES,
    BATCH_WINDOW_S,
    MAX_BATCH,
    Recorder,
    follow,
    join,
)
from launch.atomic import partial_path, replace_atomic
from launch.cli import (
    add_connect_timeout,
    add_connection,
    add_idle_timeout,
    add_log_level,
    add_out,
    add_sim,
    command_parser,
    idle_limit,
    int_within,
    non_negative_int,
    positive_float,
    positive_int,
)
from launch.logs import setup_logging
from launch.output import say
from launch.output_claim import run_claiming
from launch.stack import READY_LINES, VISUALISER

log = logging.getLogger("acs.viz")

READY_LINE = READY_LINES[VISUALISER]
"""Printed on stdout once the visualiser has joined, so launchers can start the agent after it."""

DEFAULT_VIEWER_URL = "rerun+http://127.0.0.1:9876/proxy"
"""Where ``--viewer`` streams to when no URL is given (a viewer started with ``rerun``)."""
APPLICATION_ID = "acs-viz"
"""Rerun application id of every recording (the viewer matches blueprints by it)."""
DEFAULT_PART_FRAMES = 10_000
"""Default ``--part-frames``: about 15 MB of file for one world of the 3-UAV wargame; the
footer's index grew the visualiser by about 20 MB over such a part and was freed when the
part closed (docs/visualisation.md has the measurement)."""


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface of ``acs-viz``."""
    p = command_parser("acs-viz", __doc__)
    add_sim(p, "the simulation to draw")
    add_connection(p)
    add_connect_timeout(p)
    p.add_argument("--endpoint", dest="old_endpoint", default=None, help=argparse.SUPPRESS)
    p.add_argument("--world", type=non_negative_int, default=0,
                   help="which of the K batched worlds to draw")
    add_out(p, "the .rrd recording (default when no viewer is given: "
            "runs/<sim>-<date-time>.rrd)")
    p.add_argument("--viewer", nargs="?", const=DEFAULT_VIEWER_URL, default=None,
                   metavar="URL", help="stream to a running Rerun viewer")
    p.add_argument("--spawn", action="store_true", help="start a Rerun viewer and stream to it")
    p.add_argument("--episodes", type=positive_int, default=None,
                   help="exit after this many episodes of the world have ended")
    add_idle_timeout(p, 60.0, "no frame has come")
    p.add_argument("--buffer", type=positive_int, default=DEFAULT_CAPACITY,
                   help="frames held while behind before the oldest are dropped")
    p.add_argument("--batch-window", type=positive_float, default=BATCH_WINDOW_S,
                   metavar="SECONDS",
                   help="seconds frames are gathered before being logged together (more: "
                   "fewer, larger chunks; less: a livelier live view)")
    p.add_argument("--footer", action=argparse.BooleanOptionalAction, default=True,
                   help="end every file with Rerun's RRD footer, which rerun rrd verify "
                   "checks (its index of the file's chunks is held in memory until the file "
                   "is closed; --no-footer: one file, no footer, no parts)")
    p.add_argument("--part-frames", type=positive_int, default=DEFAULT_PART_FRAMES,
                   metavar="N", help="frames in one file before the next part begins "
                   "(bounds the footer's index in memory)")
    p.add_argument("--nice", type=int_within(0, 19), default=10,
                   help="lower this process's CPU priority by this much (0: leave it)")
    p.add_argument("--analytics", action="store_true",
                   help="let Rerun collect its anonymous usage analytics (off by default)")
    add_log_level(p)
    return p


def default_save_path(sim: str) -> Path:
    """``runs/<sim>-<local date-time>.rrd``."""
    return Path("runs") / f"{sim}-{time.strftime('%Y%m%d-%H%M%S')}.rrd"


def segment_path(save: Path, run: str) -> Path:
    """Where the recording of a later run goes: ``NAME-<run>.rrd`` beside ``NAME.rrd``."""
    return save.with_name(f"{save.stem}-{run}{save.suffix}")


def open_recording(args: argparse.Namespace, feed: MonitorFeed, run: str | None = None,
                   part: int = 1, recording_id: str | None = None
                   ) -> tuple[rr.RecordingStream, Path | None]:
    """A recording stream with its sinks (file and/or viewer) and the blueprint set; with
    ``run``, the segment of a later run; with ``part`` above 1, a later part of a segment,
    under its ``recording_id`` (docs above)."""
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
    rec.set_log_time_enabled(False)  # only the simulation's timelines: tick and sim_time
    rec.set_log_tick_enabled(False)
    rec.send_recording_name(f"acs/{feed.sim} world {args.world}"
                            + (f" run {run}" if run else ""))
    save = args.out
    if save is None and args.viewer is None and not args.spawn:
        save = args.out = default_save_path(feed.sim)
    if save is not None and run is not None:
        save = segment_path(save, run)
    if save is not None:
        save = part_path(save, part)
    sinks: list = []
    if save is not None:
        save.parent.mkdir(parents=True, exist_ok=True)
        sinks.append(rr.FileSink(partial_path(save),   # renamed to `save` once complete
                                 write_footer=args.footer))
    if part == 1 and args.spawn:
        rec.spawn(connect=False)
    if args.viewer is not None or args.spawn:
        sinks.append(rr.GrpcSink(args.viewer or DEFAULT_VIEWER_URL))
    rec.set_sinks(*sinks, default_blueprint=build_blueprint(feed.info, args.world))
    return rec, save


class Segments:
    """The recordings of one ``acs-viz`` session, one per run (the recorder's
    ``new_segment``), each in parts (its ``new_part``): opening one finishes the file of the
    one before."""

    def __init__(self, args: argparse.Namespace, feed: MonitorFeed) -> None:
        self.args, self.feed = args, feed
        self.run: str | None = None
        self.part = 1
        rec, save = open_recording(args, feed)
        self.recording_id = rec.get_recording_id()
        self.first = RerunLogger(rec)
        self.saves: list[Path | None] = [save]

    def __call__(self, run: str) -> RerunLogger:
        """The logger of the segment of new run ``run`` (the old one is closed already)."""
        self.finish()
        self.run, self.part = run, 1
        rec, save = open_recording(self.args, self.feed, run)
        self.recording_id = rec.get_recording_id()
        self.saves.append(save)
        say(f"acs-viz: new run {run} of acs/{self.feed.sim}: recording it to "
            f"{save or 'the viewer'} (a new recording)", sys.stderr)
        return RerunLogger(rec)

    def next_part(self) -> RerunLogger:
        """The logger of the next part of the current segment (the current one is closed
        already); the viewer sees the same recording go on."""
        self.finish()
        self.part += 1
        rec, save = open_recording(self.args, self.feed, self.run, self.part,
                                   self.recording_id)
        self.saves.append(save)
        log.info("recording part %d to %s", self.part, save or "the viewer")
        return RerunLogger(rec)

    def finish(self) -> None:
        """Rename the current file to its final name (once it is closed)."""
        save = self.saves[-1]
        if save is not None and partial_path(save).exists():
            replace_atomic(partial_path(save), save)


def run(args: argparse.Namespace, stop: threading.Event) -> int:
    """Connect, record until stopped, flush; return the exit status."""
    try:
        feed = MonitorFeed(args.sim, connect=args.connect, capacity=args.buffer,
                           timeout_s=args.connect_timeout, zenoh_options=zenoh_options(args))
    except (FeedTimeoutError, RouterUnreachableError, ValueError) as exc:
        print(f"acs-viz: error: {exc}", file=sys.stderr)
        return 2
    with feed:
        n_worlds = feed.info.engine.n_worlds
        if not 0 <= args.world < n_worlds:
            print(f"acs-viz: error: --world {args.world} does not exist; acs/{args.sim} has "
                  f"worlds 0..{n_worlds - 1}", file=sys.stderr)
            return 2
        try:
            frame_bytes = len(feed.latest().to_bytes())
        except FeedTimeoutError as exc:
            print(f"acs-viz: error: {exc}", file=sys.stderr)
            return 2
        segments = Segments(args, feed)
        save = segments.saves[0]
        recorder = Recorder(feed.info, segments.first, world=args.world, new_segment=segments,
                            max_batch=ring_capacity(frame_bytes, MAX_BATCH, BATCH_BUDGET_BYTES),
                            new_part=segments.next_part if args.footer else None,
                            part_frames=args.part_frames)
        try:
            tick = join(recorder, feed)
            print(f"acs-viz: following acs/{feed.sim}/monitor, world {args.world}, from tick "
                  f"{tick}; recording to {save or 'the viewer'}", file=sys.stderr, flush=True)
            print(READY_LINE, flush=True)
            stats = follow(recorder, feed, stop, episodes=args.episodes,
                           window_s=args.batch_window,
                           idle_timeout_s=idle_limit(args.idle_timeout))
        except IncompatibleRunError as exc:
            failed, stats = str(exc), recorder.stats
        else:
            failed = None
        finally:
            recorder.close()
    segments.finish()
    saved = [str(s) for s in segments.saves if s is not None]
    say(f"acs-viz: logged {stats.logged} frames in {stats.batches} batches up to tick "
        f"{stats.last_tick}, {stats.dropped} dropped while behind ({feed.lost_frames} frames "
        f"not recoverable from the server's history), "
        f"{stats.segments} run(s) in {stats.parts} part(s); "
        f"{'saved ' + ', '.join(saved) if saved else 'done'}",
        sys.stderr)
    if failed is not None:
        say(f"acs-viz: error: {failed}", sys.stderr)
        return 1
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``acs-viz``."""
    parser = build_parser()
    args = parser.parse_args(argv)
    setup_logging(args)
    if args.old_endpoint is not None:
        print("acs-viz: warning: --endpoint is deprecated, use --connect (the Zenoh endpoint, "
              "as on every command; a Rerun viewer is --viewer URL)", file=sys.stderr)
        args.connect = args.connect or args.old_endpoint
    if args.connect is not None and "://" in args.connect:
        parser.error(f"--connect names the server's Zenoh endpoint (tcp/HOST:PORT); "
                     f"{args.connect!r} looks like a Rerun viewer URL: use --viewer URL")
    if not args.analytics:
        disable_rerun_analytics()
    if args.nice > 0:
        os.nice(args.nice)  # before any thread starts, so Zenoh's and Rerun's inherit it
    stop = stop_on_signals()
    return run_claiming("acs-viz", [args.out], lambda: run(args, stop))


EXIT_CODES = {0: "recorded until --episodes, a signal or an idle server; the file is complete",
              1: "recording failed (the reason on stderr)",
              2: "could not start: bad flags, no server, no such --world, or --out is "
                 "written by another live run"}
"""What each exit status of ``acs-viz`` means."""


if __name__ == "__main__":
    sys.exit(main())
