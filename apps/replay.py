"""``acs-replay``: open a recording in the Rerun viewer, or check it.

    acs-replay runs/battle.rrd             # start the viewer on it; scrub the tick timeline
    acs-replay runs/battle.rrd --web       # no display: the web viewer on http://127.0.0.1:9090
    acs-replay runs/battle.rrd --verify    # `rerun rrd verify`: is the file complete and valid?
    acs-replay runs/battle.rrd --summary   # entities, ticks and components, as text

A recording ``acs-viz`` cut into parts (``NAME.2.rrd``, ``NAME.3.rrd``... beside ``NAME.rrd``)
is opened, verified and summarised with all its parts. The viewer needs a display: where
there is none (no ``DISPLAY``, ``WAYLAND_DISPLAY`` or ``WAYLAND_SOCKET``) it says so and
exits 2, pointing to ``--web``, ``--summary`` and ``--verify``. The viewer's own server and
the web viewer listen on loopback only (``--bind 127.0.0.1``): from another machine, forward
the port (``ssh -L 9090:127.0.0.1:9090 HOST``). The viewer and ``rerun`` commands run with
Rerun's analytics disabled unless ``--analytics``.

``--verify`` is ``rerun rrd verify`` on every part: every message decodes and loads, and
the RRD footer is there and well formed (a file written with ``acs-viz --no-footer`` has
none: ``rerun rrd verify --check-footers false FILE`` checks the rest). It exits non-zero
when a file is not a valid recording: when the ``rerun`` binary does, and also when it logged
an error but exited 0 (it does so for bytes after a complete recording, e.g. a second
writer's, which it reports as "trailing bytes in rrd stream").
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
from pathlib import Path

from agents.viz.analytics import disable_rerun_analytics
from agents.viz.parts import recording_parts
from agents.viz.readback import NotARecordingError, read_recording, summary
from launch.cli import command_parser
from launch.output import say

RUN_RERUN_CLI = "import sys; from rerun_cli.__main__ import main; sys.exit(main())"
"""Runs the wheel's ``rerun`` binary and exits with its status (``python -m rerun_cli`` of
rerun-sdk 0.41 drops the status and always exits 0, so a failed verify would pass)."""
LOOPBACK = ("--bind", "127.0.0.1")
"""Where the viewer's servers listen (Rerun's own default is every interface)."""
WEB_URL = "http://127.0.0.1:9090"
"""Where ``--web`` serves the web viewer (Rerun's default port)."""
DISPLAY_VARIABLES = ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET")
"""Any of these set means a native window can open (on Linux)."""
REPORTED_ERROR = re.compile(r"ERROR|^Error:|corrupt", re.MULTILINE)
"""A line of ``rerun rrd verify``'s output that reports a problem, whatever its exit status."""


def rerun_command(*args: str) -> list[str]:
    """The bundled ``rerun`` command line with ``args`` (the wheel's own binary), exiting
    with the binary's status."""
    return [sys.executable, "-c", RUN_RERUN_CLI, *args]


def has_display() -> bool:
    """Whether the native viewer can open a window here."""
    return not sys.platform.startswith("linux") or any(os.environ.get(v)
                                                       for v in DISPLAY_VARIABLES)


def viewer_command(parts: list[str], web: bool) -> list[str]:
    """The ``rerun`` command line that shows ``parts``: the native viewer or, with ``web``,
    the web viewer; either listening on loopback only."""
    return rerun_command(*(["--web-viewer"] if web else []), *LOOPBACK, *parts)


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface of ``acs-replay``."""
    p = command_parser("acs-replay", __doc__)
    p.add_argument("recording", type=Path, help="an .rrd file written by acs-viz")
    action = p.add_mutually_exclusive_group()
    action.add_argument("--verify", action="store_true",
                        help="check the file with `rerun rrd verify` instead of opening it")
    action.add_argument("--summary", action="store_true",
                        help="print what the recording holds instead of opening it")
    action.add_argument("--web", action="store_true",
                        help=f"serve the web viewer on {WEB_URL} (loopback) instead of opening "
                        "a window")
    p.add_argument("--analytics", action="store_true",
                   help="let Rerun collect its anonymous usage analytics (off by default)")
    return p


def verify(parts: list[str]) -> int:
    """``rerun rrd verify`` on ``parts``, its output passed on; 1 when it failed or logged an
    error although it exited 0."""
    done = subprocess.run(rerun_command("rrd", "verify", *parts), capture_output=True,
                          text=True)
    sys.stdout.write(done.stdout)
    sys.stderr.write(done.stderr)
    if done.returncode == 0 and REPORTED_ERROR.search(done.stdout + done.stderr):
        print("acs-replay: error: rerun rrd verify logged an error (above) although it exited "
              "0: the recording is not whole", file=sys.stderr)
        return 1
    return done.returncode


def print_summaries(parts: list[Path]) -> int:
    """Print each part's summary; 1 (saying why) if one is not a recording."""
    for path in parts:
        try:
            text = summary(read_recording(path))
        except NotARecordingError as exc:
            print(f"acs-replay: error: {path} is not a Rerun recording ({exc})", file=sys.stderr)
            return 1
        if not say(text if len(parts) == 1 else f"== {path}\n{text}"):
            return 0   # the reader (a pager, head) is gone: nothing more to print
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``acs-replay``."""
    args = build_parser().parse_args(argv)
    if not args.recording.is_file():
        print(f"acs-replay: error: no such recording: {args.recording}", file=sys.stderr)
        return 2
    if not args.analytics:
        disable_rerun_analytics()
    parts = [str(p) for p in recording_parts(args.recording)]
    if args.summary:
        return print_summaries([Path(p) for p in parts])
    if args.verify:
        return verify(parts)
    if args.web:
        print(f"acs-replay: serving the web viewer on {WEB_URL} (Ctrl-C stops it)", flush=True)
        return subprocess.call(viewer_command(parts, web=True))
    if not has_display():
        print(f"acs-replay: error: no display here ({', '.join(DISPLAY_VARIABLES)} unset), so "
              f"the viewer cannot open a window: --web serves it on {WEB_URL} for a browser, "
              "--summary prints what the recording holds, --verify checks it",
              file=sys.stderr)
        return 2
    return subprocess.call(viewer_command(parts, web=False))


EXIT_CODES = {0: "the viewer closed, the summary was printed, or the file verified",
              1: "--verify: a file is not a valid recording (rerun failed or logged an "
                 "error); --summary: a file is not a recording",
              2: "bad flags, no such file, or no display for the viewer"}
"""What each exit status of ``acs-replay`` means."""


if __name__ == "__main__":
    sys.exit(main())
