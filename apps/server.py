"""``acs-server``: run an engine (default: the built-in ACS-like one) behind the Zenoh gateway.

    acs-server --scenario wargame --agents 3            # lockstep, one world
    acs-server --scenario spread --worlds 64 --sim s1   # 64 batched worlds as simulation s1
    acs-server --engine mpe --scenario simple_spread    # another engine (sim_server.engines)

``--engine acs`` is the deprecated name of ``acs-like``: it still works, with a warning.
From :data:`~sim_server.tuning.LARGE_BATCH_UAVS` UAVs (K x N) on, ``main`` asks the C
allocator to keep freed memory (:func:`~sim_server.tuning.keep_freed_memory`).
"""

from __future__ import annotations

import argparse
import logging
import os
import sys

from acs_bridge.assignment import check_assignment, merge_assignments, parse_assignment
from acs_bridge.history import (
    DEFAULT_BYTES,
    DEFAULT_CLIENT_BYTES_PER_S,
    DEFAULT_CLIENT_QUERIES,
    DEFAULT_FRAMES,
    DEFAULT_TOTAL_BYTES_PER_S,
    HistoryConfig,
)
from acs_bridge.host import Host, HostConfig
from acs_bridge.lifecycle import stop_on_signals
from acs_bridge.metrics import start_exporter
from acs_bridge.ownership import DEFAULT_LEASE_S
from acs_bridge.session import DEFAULT_ENDPOINT, LISTEN_ENV, open_router
from acs_bridge.shm_frames import shm_enabled_for
from acs_bridge.zenoh_config import add_zenoh_arguments, zenoh_options
from launch.cli import (
    add_idle_timeout,
    add_log_level,
    add_metrics,
    add_sim,
    command_parser,
    idle_limit,
    non_negative_int,
    positive_float,
    positive_int,
)
from launch.logs import setup_logging
from sim_server.config import ScenarioError
from sim_server.engines import (
    DEFAULT_ENGINE,
    DEPRECATED_NAMES,
    ENGINES,
    deprecation_note,
    make_engine,
)
from sim_server.kernels import KERNELS, numba_available
from sim_server.tuning import LARGE_BATCH_UAVS, keep_freed_memory

log = logging.getLogger("acs.server")


def assignment(text: str) -> tuple[str, tuple[str, ...]]:
    """argparse type: ``AGENT=UAV[,UAV...]``."""
    try:
        return parse_assignment(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def log_kernel(engine: object) -> None:
    """Log (one line) the engine's kernel; for numba, its compile or cache-load time."""
    kernel = getattr(engine, "kernel", None)
    if kernel == "numba":
        from sim_server.kernels.step import warm_up

        log.info("kernel numba: %s", warm_up().line())
    elif kernel == "numpy":
        log.info("kernel numpy%s", "" if numba_available() else " (numba is not installed)")


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface of ``acs-server``."""
    p = command_parser("acs-server", __doc__)
    p.add_argument("--engine", choices=sorted({*ENGINES, *DEPRECATED_NAMES}),
                   metavar="{" + ",".join(sorted(ENGINES)) + "}", default=DEFAULT_ENGINE,
                   help="engine behind the gateway (acs-like: the built-in ACS-like engine)")
    p.add_argument("--scenario", default="wargame",
                   help="scenario of the engine: for acs-like and jsbsim a built-in name "
                   "(wargame, spread, wargame_po) or a TOML file; for mpe "
                   "simple_spread[:max_cycles=N,local_ratio=X] (docs/engines.md)")
    p.add_argument("--agents", type=positive_int, default=None,
                   help="number of UAVs (and targets); default: the scenario's")
    p.add_argument("--worlds", type=positive_int, default=1, help="K worlds stepped together")
    p.add_argument("--kernel", choices=("auto", *KERNELS), default="auto",
                   help="how acs-like steps: numba (compiled), numpy (the reference; same "
                   "results), auto: numba where installed")
    add_sim(p, "the simulation served")
    p.add_argument("--listen", default=None,
                   help=f"Zenoh endpoint(s) to listen on (env {LISTEN_ENV}; "
                   f"default {DEFAULT_ENDPOINT})")
    p.add_argument("--connect", default=None,
                   help="Zenoh endpoint(s) of other routers to join (scale-out)")
    add_zenoh_arguments(p)
    p.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    p.add_argument("--rate", type=positive_float, default=10.0,
                   help="real-time mode: ticks per second")
    p.add_argument("--command-timeout", type=positive_float, default=5.0,
                   help="lockstep: seconds to wait for missing commands before holding them")
    p.add_argument("--stale-ticks", type=non_negative_int, default=2,
                   help="real-time mode: how many ticks late a command may still apply")
    p.add_argument("--seed", type=non_negative_int, default=0,
                   help="seed of the start-up reset")
    p.add_argument("--max-ticks", type=positive_int, default=None,
                   help="exit after this many ticks")
    add_idle_timeout(p, 0, "no client (no command, no query, no subscriber of its frames) "
                     "has been seen")
    p.add_argument("--lease", type=positive_float, default=DEFAULT_LEASE_S, metavar="SECONDS",
                   help="an agent keeps its UAVs this long after its last accepted command; "
                   "another agent's commands for them are refused (owner_conflict) until then")
    p.add_argument("--shared-control", action="store_true",
                   help="let several agents command the same UAVs (no UAV ownership)")
    p.add_argument("--assign", type=assignment, action="append", default=[],
                   metavar="AGENT=UAV[,UAV...]",
                   help="reserve UAVs for an agent: other agents' commands for them are "
                   "refused (not_assigned); repeatable; unassigned UAVs stay open to all")
    p.add_argument("--history-frames", type=non_negative_int, default=DEFAULT_FRAMES,
                   help="recent frames kept for observers to refill gaps (acs/<sim>/history)")
    p.add_argument("--history-mb", type=positive_float, default=DEFAULT_BYTES / 2**20,
                   help="megabytes of recent frames kept at most")
    p.add_argument("--history-client-mb-s", type=positive_float,
                   default=DEFAULT_CLIENT_BYTES_PER_S / 2**20,
                   help="megabytes of history replies one client is sent a second at most "
                   "(answered off the stepping loop, clients in turn)")
    p.add_argument("--history-total-mb-s", type=positive_float,
                   default=DEFAULT_TOTAL_BYTES_PER_S / 2**20,
                   help="megabytes of history replies all clients together are sent a second "
                   "at most")
    p.add_argument("--history-client-queries", type=positive_int,
                   default=DEFAULT_CLIENT_QUERIES,
                   help="history queries of one client that may wait; more are refused busy")
    add_metrics(p, "tick count and step time, frames, refusals by code, owners")
    add_log_level(p)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``acs-server``."""
    args = build_parser().parse_args(argv)
    setup_logging(args)
    if (note := deprecation_note(args.engine)) is not None:
        print(f"acs-server: warning: --engine {args.engine}: {note}", file=sys.stderr)
        args.engine = DEPRECATED_NAMES[args.engine]
    try:
        config = HostConfig(sim=args.sim, mode=args.mode, command_timeout_s=args.command_timeout,
                            rate_hz=args.rate, stale_ticks=args.stale_ticks, seed=args.seed,
                            max_ticks=args.max_ticks, idle_exit_s=idle_limit(args.idle_timeout),
                            history=HistoryConfig(
                                args.history_frames, int(args.history_mb * 2**20),
                                client_bytes_per_s=int(args.history_client_mb_s * 2**20),
                                total_bytes_per_s=int(args.history_total_mb_s * 2**20),
                                client_queries=args.history_client_queries),
                            lease_s=args.lease, shared_control=args.shared_control,
                            assignment=merge_assignments(args.assign),
                            shm=shm_enabled_for(zenoh_options(args)))
        engine = make_engine(args.engine, args.scenario, args.agents, args.worlds,
                             kernel=None if args.kernel == "auto" else args.kernel)
        log_kernel(engine)
        engine.reset(args.seed)  # a scenario whose layouts cannot be drawn fails here, clearly
        check_assignment(config.assignment, engine.info.agents)
    except (ScenarioError, ValueError, ImportError) as exc:
        print(f"acs-server: error: {exc}", file=sys.stderr)
        return 2
    if args.worlds * engine.info.n_agents >= LARGE_BATCH_UAVS:
        keep_freed_memory()  # process-wide, so chosen here by the entry point
    stop = stop_on_signals()
    try:
        session = open_router(listen=args.listen, connect=args.connect,
                              zenoh_options=zenoh_options(args))
    except Exception as exc:  # zenoh raises ZError for busy or malformed endpoints
        print(f"acs-server: error: cannot open Zenoh session: {exc}", file=sys.stderr)
        return 2
    host = Host(engine, session, config)
    try:
        exporter = start_exporter("acs-server", host.metrics, args.metrics)
    except OSError:
        host.close()
        session.close()
        return 2
    if exporter is not None:
        log.info("metrics on http://%s:%d/metrics", *exporter.server_address[:2])
    info = engine.info
    log.info("serving %s on %s (%d UAVs, %d worlds, %s) as acs/%s run %s on %s",
             info.scenario, info.engine, info.n_agents, args.worlds, args.mode, args.sim,
             host.run,
             args.listen or os.environ.get(LISTEN_ENV) or DEFAULT_ENDPOINT)
    try:
        host.serve(stop)
    finally:
        log.info("stopping after %d ticks (%d refused messages, %d timeouts)",
                 host.stepper.tick, host.refused, host.timeouts)
        if exporter is not None:
            exporter.shutdown()
        host.close()
        session.close()
    return 0


EXIT_CODES = {0: "stopped by SIGINT/SIGTERM, after --max-ticks, or idle for --idle-timeout",
              2: "bad flags, scenario or engine; the Zenoh endpoint could not be opened"}
"""What each exit status of ``acs-server`` means."""


if __name__ == "__main__":
    sys.exit(main())
