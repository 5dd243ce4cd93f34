"""``acs-up``: run compose.yaml's services as local processes, for machines without Docker.

    acs-up                         # COMPOSE_PROFILES of .env (main), until Ctrl-C
    acs-up --profile train         # the train profile instead (as docker compose does)
    acs-up --until evaluator       # stop everything once the evaluator exits
    acs-up --profile train --env ACS_TRAIN_MINUTES=1   # set a ${VAR} of compose.yaml
    acs-up -f compose.yaml -f secure/compose.secure.yaml   # merged, as docker compose -f -f
                                   # (the secured main job: acs-secure init secure)

Same command lines and environment as the containers; other services' host names map to
127.0.0.1, and so does a container's ``0.0.0.0``: the servers listen on loopback only, unless
``--all-interfaces`` keeps them listening on every interface as the containers do (plain TCP
to the whole network: docs/deploy.md and docs/security.md say when and how). ``--port
7447=PORT`` moves the servers to another port (one in use, a second deployment).
Services start in ``depends_on`` order, waiting on health checks where the condition is
``service_healthy``. ``--zenoh-config`` and ``--zenoh-cfg`` are added to every service's
command and health check (after its own, so they win). Each line of output is prefixed with
its service name. If a service fails (non-zero exit), or on Ctrl-C / SIGTERM,
every service is stopped.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

from acs_bridge.lifecycle import stop_on_signals
from acs_bridge.zenoh_config import add_zenoh_arguments, zenoh_options
from launch import procs
from launch.cli import command_parser
from launch.compose import (
    ComposeError,
    HealthCheck,
    ServiceSpec,
    load_services,
    project_environment,
)


def resolve(program: str) -> str:
    """A console script next to this interpreter if there is one, else from PATH."""
    local = Path(sys.executable).parent / program
    if local.exists():
        return str(local)
    found = shutil.which(program)
    if found is None:
        raise ComposeError(f"program {program!r} not found next to {sys.executable} or on PATH")
    return found


class Launcher:
    """Starts, watches and stops the processes of a list of services."""

    def __init__(self, services: list[ServiceSpec], workdir: Path,
                 extra_args: list[str] | None = None) -> None:
        self.services = services
        self.workdir = workdir
        self.extra_args = list(extra_args or [])
        """Appended to every command and health check (the Zenoh config flags)."""
        self.procs: dict[str, subprocess.Popen] = {}
        self.stop = threading.Event()
        self._width = max(len(s.name) for s in services)
        self._print_lock = threading.Lock()

    def _echo(self, name: str, line: str) -> None:
        with self._print_lock:
            print(f"{name:>{self._width}} | {line}", end="" if line.endswith("\n") else "\n",
                  flush=True)

    def _pump(self, name: str, proc: subprocess.Popen) -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            self._echo(name, line)

    def start(self, spec: ServiceSpec) -> None:
        """Start one service's process with its environment."""
        env = {**os.environ, **spec.environment}
        argv = [resolve(spec.command[0]), *spec.command[1:], *self.extra_args]
        proc = procs.start(argv, cwd=self.workdir, env=env, stdout=subprocess.PIPE,
                           stderr=subprocess.STDOUT, text=True)
        self.procs[spec.name] = proc
        threading.Thread(target=self._pump, args=(spec.name, proc), daemon=True).start()
        self._echo("acs-up", f"started {spec.name}: {' '.join(spec.command)}")

    def wait_healthy(self, spec: ServiceSpec, check: HealthCheck) -> None:
        """Run the health check until it passes; raise if it never does or the service dies."""
        started = time.monotonic()
        failures = 0
        argv = [resolve(check.command[0]) if check.command[0] != "sh" else "sh",
                *check.command[1:], *(self.extra_args if check.command[0] != "sh" else [])]
        while not self.stop.is_set():
            if self.procs[spec.name].poll() is not None:
                raise ComposeError(f"{spec.name} exited before it was healthy")
            result = subprocess.run(argv, cwd=self.workdir, capture_output=True, text=True,
                                    env={**os.environ, **spec.environment})
            if result.returncode == 0:
                self._echo("acs-up", f"{spec.name} is healthy")
                return
            if time.monotonic() - started > check.start_period_s:
                failures += 1
                if failures > check.retries:
                    raise ComposeError(f"{spec.name} is unhealthy: {result.stderr.strip()}")
            self.stop.wait(check.interval_s)

    def run(self, until: str | None) -> int:
        """Start everything in order, then watch; return the exit code acs-up should give."""
        by_name = {s.name: s for s in self.services}
        for spec in self.services:
            for dep, condition in spec.depends_on.items():
                check = by_name[dep].healthcheck
                if condition == "service_healthy" and check is not None:
                    self.wait_healthy(by_name[dep], check)
            if self.stop.is_set():
                return 130
            self.start(spec)
        return self._watch(until)

    def _watch(self, until: str | None) -> int:
        while not self.stop.wait(0.2):
            for name, proc in self.procs.items():
                code = proc.poll()
                if code is None:
                    continue
                if name == until or code != 0:
                    self._echo("acs-up", f"{name} exited with code {code}; stopping all")
                    return code
        return 130

    def shutdown(self) -> None:
        """SIGTERM every running service in reverse start order; kill stragglers after 10 s."""
        procs.stop_all(list(self.procs.values()), timeout_s=10)


def _port_map(items: list[str]) -> dict[int, int]:
    ports = {}
    for item in items:
        old, sep, new = item.partition("=")
        if not sep or not old.isdigit() or not new.isdigit():
            raise ComposeError(f"--port takes OLD=NEW port numbers, got {item!r}")
        ports[int(old)] = int(new)
    return ports


def _env_overrides(items: list[str]) -> dict[str, str]:
    env = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ComposeError(f"--env takes KEY=VALUE, got {item!r}")
        env[key] = value
    return env


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface of ``acs-up``."""
    p = command_parser("acs-up", __doc__)
    p.add_argument("-f", "--file", type=Path, action="append", default=None,
                   help="compose file (repeatable: later files override earlier ones, as "
                   "with docker compose; default compose.yaml)")
    p.add_argument("--profile", action="append", default=[],
                   help="run this profile (repeatable; default: COMPOSE_PROFILES of .env)")
    p.add_argument("--env", action="append", default=[], metavar="KEY=VALUE",
                   help="set a variable compose.yaml interpolates (over .env and the shell)")
    p.add_argument("--until", default=None, help="stop everything when this service exits")
    p.add_argument("--port", action="append", default=[], metavar="OLD=NEW",
                   help="run with port OLD remapped to NEW (repeatable)")
    p.add_argument("--all-interfaces", action="store_true",
                   help="listen on every interface where compose.yaml says 0.0.0.0 (default: "
                   "loopback only)")
    add_zenoh_arguments(p)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``acs-up``."""
    args = build_parser().parse_args(argv)
    files = args.file or [Path("compose.yaml")]
    try:
        env = project_environment(files[0], _env_overrides(args.env))
        services = load_services(files, args.profile, _port_map(args.port), env,
                                 args.all_interfaces)
        if args.until is not None and args.until not in {s.name for s in services}:
            raise ComposeError(f"--until names {args.until!r}, which is not a running service")
        for spec in services:
            resolve(spec.command[0])
    except ComposeError as exc:
        print(f"acs-up: error: {exc}", file=sys.stderr)
        return 2
    launcher = Launcher(services, files[0].resolve().parent, zenoh_options(args).argv())
    stop_on_signals(launcher.stop)
    try:
        return launcher.run(args.until)
    except ComposeError as exc:
        print(f"acs-up: error: {exc}", file=sys.stderr)
        return 1
    finally:
        launcher.shutdown()


EXIT_CODES = {0: "every service ended well (or --until's service did)",
              1: "a service failed; everything was stopped",
              2: "bad flags or compose file",
              130: "interrupted (Ctrl-C)"}
"""What each exit status of ``acs-up`` means."""


if __name__ == "__main__":
    sys.exit(main())
