"""``python -m acs_bridge.health``: exit 0 when a server's ``info`` queryable answers.

Used as the container health check: ``python -m acs_bridge.health --sim demo``.
"""

from __future__ import annotations

import argparse
import sys

from acs_bridge.client import Client, GatewayTimeoutError
from acs_bridge.session import RouterUnreachableError, add_server_endpoint_argument
from acs_bridge.zenoh_config import zenoh_options


def main(argv: list[str] | None = None) -> int:
    """Query ``acs/<sim>/info`` once; print the scenario and exit 0, or exit 1."""
    p = argparse.ArgumentParser(prog="acs-health", description=__doc__.splitlines()[0])
    p.add_argument("--sim", default="default")
    add_server_endpoint_argument(p)
    p.add_argument("--connect-timeout", type=float, default=3.0,
                   help="seconds to wait for the server to answer")
    args = p.parse_args(argv)
    try:
        with Client(sim=args.sim, connect=args.connect, agent="health",
                    timeout_s=args.connect_timeout, commands=False,
                    zenoh_options=zenoh_options(args)) as client:
            info = client.info
    except (GatewayTimeoutError, RouterUnreachableError, ValueError) as exc:
        print(f"unhealthy: {exc}", file=sys.stderr)
        return 1
    print(f"healthy: acs/{info.sim} serves {info.engine.scenario} "
          f"({info.engine.n_agents} UAVs, {info.engine.n_worlds} worlds, {info.mode})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
