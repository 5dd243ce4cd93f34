"""``acs-replay``: open a recording in the Rerun viewer, or check it.

    acs-replay runs/battle.rrd             # start the viewer on it; scrub the tick timeline
    acs-replay runs/battle.rrd --verify    # `rerun rrd verify`: is the file complete and valid?
    acs-replay runs/battle.rrd --summary   # entities, ticks and components, as text

The viewer and ``rerun`` commands run with Rerun's analytics disabled unless ``--analytics``.
``--verify`` checks that every message of the file decodes and loads; it does not ask for an
RRD footer, which ``acs-viz`` writes only with ``--footer``. Its exit status is the
``rerun`` binary's: non-zero when the file is not a valid recording.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

from agents.viz.analytics import disable_rerun_analytics
from agents.viz.readback import read_recording, summary
from launch.cli import command_parser

RUN_RERUN_CLI = "import sys; from rerun_cli.__main__ import main; sys.exit(main())"
"""Runs the wheel's ``rerun`` binary and exits with its status (``python -m rerun_cli`` of
rerun-sdk 0.41 drops the status and always exits 0, so a failed verify would pass)."""


def rerun_command(*args: str) -> list[str]:
    """The bundled ``rerun`` command line with ``args`` (the wheel's own binary), exiting
    with the binary's status."""
    return [sys.executable, "-c", RUN_RERUN_CLI, *args]


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface of ``acs-replay``."""
    p = command_parser("acs-replay", __doc__)
    p.add_argument("recording", type=Path, help="an .rrd file written by acs-viz")
    action = p.add_mutually_exclusive_group()
    action.add_argument("--verify", action="store_true",
                        help="check the file with `rerun rrd verify` instead of opening it")
    action.add_argument("--summary", action="store_true",
                        help="print what the recording holds instead of opening it")
    p.add_argument("--analytics", action="store_true",
                   help="let Rerun collect its anonymous usage analytics (off by default)")
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``acs-replay``."""
    args = build_parser().parse_args(argv)
    if not args.recording.is_file():
        print(f"acs-replay: error: no such recording: {args.recording}", file=sys.stderr)
        return 2
    if not args.analytics:
        disable_rerun_analytics()
    if args.summary:
        print(summary(read_recording(args.recording)))
        return 0
    if args.verify:
        return subprocess.call(rerun_command("rrd", "verify", "--check-footers", "false",
                                             str(args.recording)))
    return subprocess.call(rerun_command(str(args.recording)))


EXIT_CODES = {0: "the viewer closed, the summary was printed, or the file verified",
              1: "--verify: the file is not a valid recording (rerun's status)",
              2: "bad flags or no such file"}
"""What each exit status of ``acs-replay`` means."""


if __name__ == "__main__":
    sys.exit(main())
