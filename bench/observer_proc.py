"""A stand-alone observer for the stall tests and benchmark: it follows one simulation and, on
SIGINT or SIGTERM, writes what it got as JSON.

    python -m bench.observer_proc --sim S --connect E --out seen.json [--frame-key]
                                  [--zenoh-cfg KEY:VALUE ...]

With ``--frame-key`` it is a version-1 style listener instead: a listen-only client on the
lossless ``frame`` key (what the evaluator was before it became an observer), to show what a
stalled subscriber of a BLOCK key does to the server. Prints ``observer: ready`` on stderr
once subscribed.
"""

from __future__ import annotations

import json
import sys
from dataclasses import asdict
from pathlib import Path

from acs_bridge.client import Client
from acs_bridge.lifecycle import stop_on_signals
from acs_bridge.zenoh_config import add_zenoh_arguments, zenoh_options
from launch.cli import command_parser


def ranges(values: list[int]) -> list[list[int]]:
    """Sorted ints as ``[first, last]`` runs of consecutive values."""
    out: list[list[int]] = []
    for v in sorted(values):
        if out and v == out[-1][1] + 1:
            out[-1][1] = v
        else:
            out.append([v, v])
    return out


def main(argv: list[str] | None = None) -> int:
    """Follow until stopped; write the seqs seen, what was lost and what was refused."""
    p = command_parser("python -m bench.observer_proc", __doc__)
    p.add_argument("--sim", required=True)
    p.add_argument("--connect", required=True)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--frame-key", action="store_true")
    add_zenoh_arguments(p)
    args = p.parse_args(argv)
    stop = stop_on_signals()
    client = Client(sim=args.sim, connect=args.connect, agent="observer", commands=False,
                    observer=not args.frame_key, zenoh_options=zenoh_options(args))
    print("observer: ready", file=sys.stderr, flush=True)
    seqs: list[int] = []
    with client:
        while not stop.is_set():
            frame = client.next_frame(timeout_s=0.1)
            if frame is not None:
                seqs.append(frame.seq)
        args.out.write_text(json.dumps({
            "run": client.run, "seen": ranges(seqs), "frames": len(seqs),
            "in_order": seqs == sorted(seqs), "lost": [asdict(r) for r in client.lost],
            "lost_frames": client.lost_frames, "before_join": client.before_join,
            "rejected": client.rejected.as_dict()}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
