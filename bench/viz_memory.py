"""The visualiser's memory while it records: footer and parts, one file, no footer.

    python -m bench.viz_memory --seconds 150 --worlds 16                       # the default
    python -m bench.viz_memory --seconds 150 -- --part-frames 1000000          # one file
    python -m bench.viz_memory --seconds 150 -- --no-footer

Starts a lockstep server of the 3-UAV wargame with ``--worlds`` worlds, ``acs-viz``
recording world 0 to a temporary file (with the ``acs-viz`` flags after ``--``) and the greedy
agent, on a fresh loopback endpoint; samples the visualiser's resident memory
(``/proc/PID/status``, as :mod:`bench.soak`) every ``--interval`` seconds, then stops
everything and prints one JSON line: the flags, the samples ``[seconds, MB]`` and the files
written with their sizes (``--out`` also writes it).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path
from typing import Any

from bench.soak import rss_mb
from launch.atomic import write_json_atomic
from launch.cli import command_parser, positive_float, positive_int
from launch.stack import AGENT, VISUALISER, ServerSpec, Stack

SIM = "vizmem"


def measure(seconds: float, worlds: int, interval_s: float, viz_flags: list[str]
            ) -> dict[str, Any]:
    """Run the stack for ``seconds``; the samples and the files."""
    with tempfile.TemporaryDirectory() as tmp, Stack(SIM) as stack:
        stack.start_server(ServerSpec("wargame", 3, worlds, 0, idle_timeout_s=None))
        viz = stack.start_client("viz", VISUALISER, "--out", str(Path(tmp) / "rec.rrd"),
                                 "--nice", "0", "--log-level", "WARNING", *viz_flags,
                                 ready=True)
        stack.start_client("agent", AGENT, "--log-level", "WARNING")
        started, samples = time.monotonic(), []
        while (elapsed := time.monotonic() - started) < seconds:
            time.sleep(min(interval_s, seconds - elapsed))   # a sampling period, not a sync
            samples.append([round(time.monotonic() - started, 1), rss_mb(viz.pid)])
        stack.stop()
        files = {p.name: round(p.stat().st_size / 1e6, 1) for p in sorted(Path(tmp).iterdir())}
    return {"worlds": worlds, "viz_flags": viz_flags, "samples": samples, "files_mb": files}


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m bench.viz_memory``."""
    p = command_parser("python -m bench.viz_memory", __doc__)
    p.add_argument("--seconds", type=positive_float, default=150.0)
    p.add_argument("--worlds", type=positive_int, default=16, help="K batched worlds")
    p.add_argument("--interval", type=positive_float, default=5.0,
                   help="seconds between samples")
    p.add_argument("--out", type=Path, default=None, help="also write the JSON here")
    p.add_argument("viz_flags", nargs=argparse.REMAINDER,
                   help="acs-viz flags, after --")
    args = p.parse_args(argv)
    flags = args.viz_flags[1:] if args.viz_flags[:1] == ["--"] else args.viz_flags
    result = measure(args.seconds, args.worlds, args.interval, flags)
    if args.out is not None:
        write_json_atomic(args.out, result)
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
