"""``python -m bench.secure_bench``: the cost of security on the lockstep rate, in one run.

    python -m bench.secure_bench                      # 3 rounds of 3 s per variant
    python -m bench.secure_bench --seconds 5 --rounds 5 --worlds 16 --out secure.json

One server (``python -m apps.server``, the 4-UAV wargame, lockstep) and one client stepping it
with a fixed command, as ``acs-bench``'s lockstep figure (:func:`bench.measure.served`), over
three links, taken in turns so that a change of load hits them alike:

- ``plain``: TCP, no Zenoh config (the gateway's default);
- ``tls``: TLS with client certificates (mTLS), no user/password, no access control;
- ``secured``: what ``acs-secure`` deploys: mTLS, user/password and access control, the
  client being an agent identity.

The keys are made for the run by ``acs-secure init`` in a temporary folder and deleted
after. The client joins the server's start-up reset (an agent may not reset) in every
variant. Prints the median steps/s and step latency of each, and the median over rounds of
its rate over ``plain``'s in the same round (robust to load that drifts between rounds).
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

from acs_bridge.zenoh_config import ZenohOptions
from bench import measure
from launch.atomic import write_json_atomic
from launch.cli import command_parser, int_within, positive_float
from launch.procs import module
from launch.secure.configs import CONFIG_FILE

SIM = "bench"
"""The simulation id of every run."""
AGENT = "bench"
"""The client's agent id (identity ``agent-bench``)."""
NO_AUTH = (("transport/auth/usrpwd/user", "null"), ("transport/auth/usrpwd/password", "null"))
"""Overrides that take the user/password out of a config."""


def links(folder: Path) -> dict[str, measure.Link]:
    """The three variants, from the deployment in ``folder``."""
    server = folder / "server" / CONFIG_FILE
    client = folder / f"agent-{AGENT}" / CONFIG_FILE
    tls_server = ZenohOptions(server, (*NO_AUTH, ("transport/auth/usrpwd/dictionary_file",
                                                  "null"), ("access_control/enabled", "false")))
    return {
        "plain": measure.Link(reset=False),
        "tls": measure.Link("tls", tls_server, ZenohOptions(client, NO_AUTH), reset=False),
        "secured": measure.Link("tls", ZenohOptions(server), ZenohOptions(client),
                                reset=False),
    }


def measure_rounds(worlds: int, seconds: float, rounds: int) -> dict[str, list[Any]]:
    """Every variant ``rounds`` times, in turns; the timings of each."""
    with tempfile.TemporaryDirectory(prefix="acs-secure-bench-") as tmp:
        folder = Path(tmp) / "secure"
        made = subprocess.run(module("apps.secure", "init", str(folder), "--no-compose",
                                     "--sim", SIM, "--agent", AGENT), stdout=sys.stderr)
        if made.returncode:
            raise RuntimeError(f"acs-secure init failed (exit {made.returncode})")
        variants = links(folder)
        timings: dict[str, list[Any]] = {name: [] for name in variants}
        for round_no in range(rounds):
            for name, link in variants.items():
                print(f"secure_bench: round {round_no + 1}/{rounds}: {name} ...",
                      file=sys.stderr, flush=True)
                timings[name].append(measure.served(worlds, seconds, link, SIM, AGENT))
    return timings


def summary(timings: dict[str, list[Any]], args: argparse.Namespace) -> dict[str, Any]:
    """The JSON document: medians per variant and ratios to ``plain``."""
    doc: dict[str, Any] = {
        "tool": "bench.secure_bench", "format": 1,
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "machine": {"cores": os.cpu_count(), "platform": platform.platform(),
                    "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg")
                    else None},
        "worlds": args.worlds, "seconds": args.seconds, "rounds": args.rounds,
        "scenario": measure.SCENARIO, "agents": measure.AGENTS, "variants": {}}
    plain = timings["plain"]
    for name, runs in timings.items():
        doc["variants"][name] = {
            "steps_per_s": statistics.median(t.rate for t in runs),
            "steps_per_s_each": [t.rate for t in runs],
            "p50_us": statistics.median(t.p50_us for t in runs),
            "ratio_to_plain": statistics.median(t.rate / p.rate for t, p in
                                                zip(runs, plain, strict=True))}
    return doc


def print_table(doc: dict[str, Any]) -> None:
    """The medians, aligned."""
    print(f"lockstep, {doc['scenario']} {doc['agents']} UAVs, K={doc['worlds']}, "
          f"{doc['rounds']} rounds x {doc['seconds']:g} s (median)")
    print(f"{'variant':10s} {'steps/s':>10s} {'p50 us':>9s} {'x plain':>8s}  each round "
          "(x plain: median of the per-round ratios)")
    for name, v in doc["variants"].items():
        each = ", ".join(f"{r:,.0f}" for r in v["steps_per_s_each"])
        print(f"{name:10s} {v['steps_per_s']:>10,.0f} {v['p50_us']:>9,.0f} "
              f"{v['ratio_to_plain']:>8.3f}  {each}")


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m bench.secure_bench``."""
    p = command_parser("python -m bench.secure_bench", __doc__)
    p.add_argument("--seconds", type=positive_float, default=3.0,
                   help="timed seconds per variant and round")
    p.add_argument("--rounds", type=int_within(1, 65536), default=3, help="rounds of the three")
    p.add_argument("--worlds", type=int_within(1, 65536), default=1, help="K worlds of the server")
    p.add_argument("--out", type=Path, default=None, help="also write the figures here")
    args = p.parse_args(argv)
    try:
        doc = summary(measure_rounds(args.worlds, args.seconds, args.rounds), args)
    except Exception as exc:  # a benchmark reports what failed, without a traceback
        print(f"secure_bench: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    if args.out is not None:
        write_json_atomic(args.out, doc)
    print_table(doc)
    return 0


if __name__ == "__main__":
    sys.exit(main())
