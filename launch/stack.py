"""One way to compose a stack: a server and the clients that talk to it, as child processes.

Every launcher (``acs-demo``, ``acs-eval``, ``acs-train``), the research scripts, the
benchmarks and the tests build their processes here, so the command lines of the server and
of each client, how readiness is awaited and how everything is stopped exist once:

    with Stack("demo", zenoh_args) as stack:
        stack.start_server(ServerSpec("wargame", agents=3, worlds=8, seed=12345))
        stack.start_client("evaluator", EVALUATOR, "--episodes", "5", ready=True)
        stack.start_client("agent", AGENT, "--policy", "greedy")
        ended = stack.wait("evaluator")     # raises ChildFailedError if another one died

A :class:`Stack` owns a fresh loopback endpoint (or the one given); its server listens there
and every client gets ``--sim``, ``--connect`` and the Zenoh flags. Leaving the block stops
every child, last started first (SIGTERM, then SIGKILL). The ready lines the launchers wait
for are defined here (:data:`READY_LINES`), and the commands print them.
"""

from __future__ import annotations

import subprocess
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from acs_bridge.client import Client, GatewayTimeoutError
from acs_bridge.session import RouterUnreachableError, free_loopback_endpoint
from acs_bridge.zenoh_config import ZenohOptions
from launch.procs import module, start, stop_all, wait_for_line
from launch.watch import (
    SERVER_IDLE_EXIT_S,
    SERVER_START_S,
    ChildExit,
    failed_exits,
    wait_for,
    wait_until_serving,
)

SERVER = "apps.server"
"""The module of ``acs-server``."""
AGENT = "apps.agent"
"""The module of ``acs-agent``."""
EVALUATOR = "apps.evaluator"
"""The module of ``acs-evaluator``."""
TRAINER = "apps.trainer"
"""The module of ``acs-trainer``."""
VISUALISER = "apps.viz"
"""The module of ``acs-viz``."""

READY_LINES = {
    EVALUATOR: "evaluator: listening",
    TRAINER: "trainer: ready",
    VISUALISER: "acs-viz: recording",
    "apps.router": "router: ready",
}
"""The stdout line each client command prints once it is subscribed (a launcher starts the
agent only after the clients that must see every frame have printed theirs)."""

READY_TIMEOUT_S = 120.0
"""How long :meth:`Stack.start_client` waits for a ready line."""


@dataclass(frozen=True)
class ServerSpec:
    """What a stack's server serves: its ``acs-server`` flags beyond the endpoint and sim
    (a field left None leaves the server's own default)."""

    scenario: str | None = "wargame"
    """Built-in scenario name or TOML file."""
    agents: int | None = 3
    """UAVs per world."""
    worlds: int | None = 1
    """K worlds stepped together."""
    seed: int | None = 0
    """Seed of the layouts."""
    engine: str | None = None
    """``acs-server --engine``."""
    command_timeout_s: float | None = None
    """``acs-server --command-timeout``."""
    idle_timeout_s: float | None = SERVER_IDLE_EXIT_S
    """``acs-server --idle-timeout``: a server a launcher starts exits this long after its
    last client, should the launcher vanish without stopping it."""
    log_level: str | None = "WARNING"
    """``acs-server --log-level``."""
    extra: tuple[str, ...] = ()
    """Any other ``acs-server`` flags."""

    def argv(self) -> list[str]:
        """The ``acs-server`` flags of this spec."""
        flags = (("--scenario", self.scenario), ("--agents", self.agents),
                 ("--worlds", self.worlds), ("--seed", self.seed), ("--engine", self.engine),
                 ("--command-timeout", self.command_timeout_s),
                 ("--idle-timeout", self.idle_timeout_s), ("--log-level", self.log_level))
        out = [x for flag, value in flags if value is not None
               for x in (flag, f"{value:g}" if isinstance(value, float) else str(value))]
        return out + list(self.extra)


RAW = ServerSpec(None, None, None, None, idle_timeout_s=None, log_level=None)
"""A spec that passes no flag of its own (its ``extra`` says everything)."""


class Stack:
    """A server and its clients as child processes, stopped together (a context manager)."""

    def __init__(self, sim: str, zenoh_args: Sequence[str] = (), endpoint: str | None = None,
                 zenoh_options: ZenohOptions | None = None) -> None:
        self.sim = sim
        """The simulation id every process of the stack uses."""
        self.endpoint = endpoint or free_loopback_endpoint()
        """Where the server listens and the clients connect."""
        self.zenoh_args = list(zenoh_args)
        """Zenoh configuration flags given to every process."""
        self.zenoh_options = zenoh_options
        """The same options, for the launcher's own readiness checks."""
        self.procs: dict[str, subprocess.Popen] = {}
        """Every child started, by name, in start order."""

    def server_command(self, spec: ServerSpec, module_name: str = SERVER) -> list[str]:
        """The command line of the stack's server."""
        return module(module_name, "--listen", self.endpoint, "--sim", self.sim,
                      *spec.argv(), *self.zenoh_args)

    def client_command(self, module_name: str, *args: str) -> list[str]:
        """The command line of a client of the stack's server."""
        return module(module_name, "--sim", self.sim, "--connect", self.endpoint,
                      *self.zenoh_args, *args)

    def serving(self) -> bool:
        """Whether the stack's server answers ``info`` (2 s a try)."""
        try:
            with Client(sim=self.sim, connect=self.endpoint, agent="launcher", timeout_s=2.0,
                        commands=False, zenoh_options=self.zenoh_options) as client:
                return client.info is not None
        except (GatewayTimeoutError, RouterUnreachableError):
            return False

    def start_server(self, spec: ServerSpec, name: str = "server", module_name: str = SERVER,
                     timeout_s: float = SERVER_START_S, **popen: Any) -> subprocess.Popen:
        """Start the server and wait until it answers ``info`` (an engine in a process of its
        own takes seconds to start); raises ``ChildFailedError`` if it exits first."""
        proc = self._start(name, self.server_command(spec, module_name), popen)
        wait_until_serving(proc, self.serving, timeout_s)
        return proc

    def start_client(self, name: str, module_name: str, *args: str, ready: bool = False,
                     ready_timeout_s: float = READY_TIMEOUT_S, **popen: Any
                     ) -> subprocess.Popen:
        """Start a client; with ``ready``, wait for its ready line on its stdout (which is
        then a text pipe the caller may read on)."""
        if ready:
            popen.update(stdout=subprocess.PIPE, text=True)
        proc = self._start(name, self.client_command(module_name, *args), popen)
        if ready:
            wait_for_line(proc, READY_LINES[module_name], timeout_s=ready_timeout_s)
        return proc

    def start_command(self, name: str, argv: Sequence[str], **popen: Any) -> subprocess.Popen:
        """Start any other child (a router, a bench helper) as part of the stack."""
        return self._start(name, list(argv), popen)

    def _start(self, name: str, argv: list[str], popen: Mapping[str, Any]) -> subprocess.Popen:
        if name in self.procs:
            raise ValueError(f"the stack already has a child named {name!r}")
        proc = self.procs[name] = start(argv, **popen)
        return proc

    def wait(self, main: str) -> ChildExit:
        """Wait until child ``main`` exits; raises ``ChildFailedError`` naming another child
        that exits first."""
        return wait_for(self.procs, main)

    def failed(self) -> list[ChildExit]:
        """The children that have exited badly."""
        return failed_exits(self.procs)

    def stop(self, timeout_s: float | None = None) -> None:
        """Stop every child still running, last started first."""
        stop_all(list(self.procs.values()), *(() if timeout_s is None else (timeout_s,)))

    def __enter__(self) -> Stack:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
