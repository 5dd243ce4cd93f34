"""``acs-replay``: open a recording in the Rerun viewer, or check it.

    acs-replay runs/battle.rrd             # start the viewer on it; scrub the tick timeline
    acs-replay runs/battle.rrd --verify    # `rerun rrd verify`: is the file complete and valid?
    acs-replay runs/battle.rrd --summary   # entities, ticks and components, as text

The viewer and ``rerun`` commands run with Rerun's analytics disabled unless ``--analytics``.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

from agents.viz.analytics import disable_rerun_analytics
from agents.viz.readback import read_recording, summary


def rerun_command(*args: str) -> list[str]:
    """The bundled ``rerun`` command line with ``args`` (the wheel's own binary)."""
    return [sys.executable, "-m", "rerun_cli", *args]


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface of ``acs-replay``."""
    p = argparse.ArgumentParser(prog="acs-replay", description=__doc__.splitlines()[0])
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
        return subprocess.call(rerun_command("rrd", "verify", str(args.recording)))
    return subprocess.call(rerun_command(str(args.recording)))


if __name__ == "__main__":
    sys.exit(main())
