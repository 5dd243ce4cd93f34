"""Scale-out benchmark: total agent-steps/s with 1, 2 and 3 servers joined through a router.

    python -m bench.scaleout_bench --seconds 5 --worlds 16

For each N in ``--servers`` it starts ``acs-router``, N servers (``--sim s0..``, K worlds each,
own port, ``--connect`` the router) and one greedy agent per server connected to the router,
then counts the frames of every sim on one client session through the router (the place the
trainer sits in scale-out) over a timed window. agent-steps = frames x K x UAVs, summed over
sims. Everything runs on this machine, so N servers share its cores.
"""

from __future__ import annotations

import contextlib
import os
import platform
import subprocess
import time

from acs_bridge.client import Client
from acs_bridge.session import free_loopback_endpoint
from launch.cli import command_parser
from launch.procs import check_alive, module, running
from launch.stack import AGENT, ServerSpec, Stack


def count_frames(clients: list[Client], seconds: float) -> tuple[list[int], float]:
    """Frames received per client during ``seconds`` (queues drained first)."""
    for c in clients:
        while c.next_frame(timeout_s=0.0) is not None:
            pass
    counts = [0] * len(clients)
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        for i, c in enumerate(clients):
            frame = c.next_frame(timeout_s=0.001)   # a short wait, then drain the queue
            while frame is not None:
                counts[i] += 1
                frame = c.next_frame(timeout_s=0.0)
    return counts, time.perf_counter() - start


def quiet(argv: list[str]) -> contextlib.AbstractContextManager[subprocess.Popen]:
    """A child running for a ``with`` block, its stdout discarded."""
    return running(argv, stdout=subprocess.DEVNULL)


def measure(n_servers: int, worlds: int, agents: int, seconds: float) -> dict[str, float]:
    """Total and per-server agent-steps/s with ``n_servers`` servers behind one router."""
    router = free_loopback_endpoint()
    sims = [f"s{i}" for i in range(n_servers)]
    with contextlib.ExitStack() as stack:
        procs = [stack.enter_context(quiet(module("apps.router", "--listen", router)))]
        for sim in sims:
            spec = ServerSpec(agents=agents, worlds=worlds, extra=("--connect", router))
            procs.append(stack.enter_context(quiet(Stack(sim).server_command(spec))))
        clients = [stack.enter_context(Client(sim=sims[0], connect=router, agent="bench",
                                              timeout_s=60))]
        clients += [stack.enter_context(Client(sim=s, agent="bench", timeout_s=60,
                                               session=clients[0].session)) for s in sims[1:]]
        for sim in sims:
            procs.append(stack.enter_context(quiet(Stack(sim, endpoint=router).client_command(
                AGENT, "--agent", "a" + sim, "--log-level", "WARNING"))))
        for c in clients:   # warm-up: every agent is flying
            if c.next_frame(timeout_s=60) is None:
                raise RuntimeError(f"no frame from acs/{c.sim}")
        counts, secs = count_frames(clients, seconds)
        for proc in procs:
            check_alive(proc, " ".join(map(str, proc.args[1:4])))
    per = [c * worlds * agents / secs for c in counts]
    return {"servers": n_servers, "total": sum(per), "per_server_mean": sum(per) / len(per),
            "ticks_per_s": sum(counts) / secs / n_servers}


def main(argv: list[str] | None = None) -> int:
    """Entry point: print the figures side by side as a Markdown table."""
    p = command_parser("python -m bench.scaleout_bench", __doc__)
    p.add_argument("--servers", type=int, nargs="+", default=[1, 2, 3])
    p.add_argument("--worlds", type=int, default=16, help="K worlds per server")
    p.add_argument("--agents", type=int, default=3, help="UAVs per world")
    p.add_argument("--seconds", type=float, default=5.0, help="timed window per setting")
    args = p.parse_args(argv)
    rows = [measure(n, args.worlds, args.agents, args.seconds) for n in args.servers]
    print(f"scale-out, wargame {args.agents} UAVs, K={args.worlds} worlds per server, greedy "
          f"agents, {args.seconds:g}s windows; {platform.node()}, {platform.processor() or ''}"
          f" {len(os.sched_getaffinity(0))} cores")
    print("| servers | total agent-steps/s | per server | ticks/s per server |")
    print("|--------:|--------------------:|-----------:|-------------------:|")
    for r in rows:
        print(f"| {r['servers']} | {r['total']:,.0f} | {r['per_server_mean']:,.0f} | "
              f"{r['ticks_per_s']:,.0f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
