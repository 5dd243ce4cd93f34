"""``python -m sim_server.engines.bluesky_bench``: start-up time and steps/s of the bluesky
engine (docs/benchmarks.md, "The bluesky engine").

For each K it builds ``make_engine("bluesky", "wargame", 3, K)`` (BlueSky started by the
engine: start-up is process start to the plugin's first answer, with BlueSky's navigation
cache already built unless ``--cold``), resets, warms up 20 steps, then times ``--steps``
whole ``engine.step`` calls with the hold command, best of three; and the round trip of an
empty ``ACSSTEP`` (no command, no advance). Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time

from sim_server.engines import make_engine
from sim_server.engines.bluesky_process import CACHE_ENV


def measure(worlds: int, steps: int) -> dict[str, float]:
    """Start-up, steps/s and empty round trip of one engine of ``worlds`` worlds."""
    began = time.monotonic()
    engine = make_engine("bluesky", "wargame", 3, worlds)
    start_s = time.monotonic() - began
    try:
        engine.reset(0)
        hold = engine.hold_command()
        for _ in range(20):
            engine.step(*hold)
        rates = []
        for _ in range(3):
            began = time.monotonic()
            for _ in range(steps):
                engine.step(*hold)
            rates.append(steps / (time.monotonic() - began))
        link = engine.movement.link
        began = time.monotonic()
        for _ in range(steps):
            link.request([], 0.0, [], 10.0)
        rtt_ms = (time.monotonic() - began) / steps * 1e3
    finally:
        engine.close()
    return {"worlds": worlds, "start_s": round(start_s, 2), "steps_per_s": round(max(rates), 1),
            "uav_ticks_per_s": round(max(rates) * worlds * 3), "empty_rtt_ms": round(rtt_ms, 2)}


def main(argv: list[str] | None = None) -> int:
    """Entry point: measure each ``--worlds`` K, print the JSON."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--worlds", type=int, nargs="+", default=[1, 8])
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--cold", action="store_true", help="start with an empty BlueSky cache")
    args = p.parse_args(argv)
    cold = tempfile.mkdtemp(prefix="acs-bluesky-cold-") if args.cold else None
    if cold:
        os.environ[CACHE_ENV] = cold
    try:
        rows = [measure(k, args.steps) for k in args.worlds]
    finally:
        if cold:
            shutil.rmtree(cold, ignore_errors=True)
    print(json.dumps({"cold_cache": bool(cold), "load_average": os.getloadavg(),
                      "cpus": os.cpu_count(), "runs": rows}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
