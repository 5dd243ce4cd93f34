"""The compose override that runs a compose file's services secured.

Derived from the compose file itself (read raw, so ``${VAR:-default}`` stays for compose to
fill), so it follows whatever services that file has:

- a server (``acs-server``): its ``--listen`` endpoints become ``tls/``, ``--zenoh-config``
  names the server identity's config; its health check connects over ``tls/`` as the
  ``observer`` identity;
- every other service: ``ACS_ZENOH_CONNECT`` becomes ``tls/`` and ``ZENOH_CONFIG`` names
  the config of its identity (``acs-agent --agent ID``: ``agent-ID``; ``acs-trainer``:
  ``trainer``; ``acs-evaluator``, ``acs-viz``: ``observer``);
- each service mounts, read only, only the folders of the identities it uses;
- with an assignment (``acs-secure init --agent alpha=uav_0,uav_1 --agent bravo=uav_2``), every
  agent service whose ``--agent`` the assignment does not name flies the assigned agents
  instead: the service itself as the first (``--agent alpha``), a copy of it named
  ``SERVICE-ID`` for each other one (``agent-bravo``), so that every reserved UAV has its
  agent and no agent is left owning nothing.

Used as ``docker compose -f compose.yaml -f DIR/compose.secure.yaml up`` (or ``acs-up`` with
the same ``-f`` flags).
"""

from __future__ import annotations

import copy
import re
from pathlib import Path
from typing import Any

import yaml

from launch.compose import ComposeError
from launch.secure.configs import CONFIG_FILE

CONTAINER_WORKDIR = "/app"
"""The image's working directory (``WORKDIR`` of the Dockerfile)."""
PROGRAM_IDENTITY = {"acs-trainer": "trainer", "acs-evaluator": "observer",
                    "acs-viz": "observer"}
"""Identity of the client programs that are not agents."""
DEFAULT_AGENT = "agent"
"""``acs-agent --agent``'s default."""


def tls(text: str) -> str:
    """``text`` with every ``tcp/`` endpoint made ``tls/``."""
    return re.sub(r"\btcp/", "tls/", text)


def flag_value(command: list[str], flag: str) -> str | None:
    """The value after ``flag`` in ``command`` (or of ``flag=VALUE``), if there is one."""
    for i, arg in enumerate(command):
        if arg == flag and i + 1 < len(command):
            return str(command[i + 1])
        if str(arg).startswith(flag + "="):
            return str(arg).split("=", 1)[1]
    return None


def with_flag(command: list[str], flag: str, value: str) -> list[str]:
    """``command`` with ``flag``'s value set to ``value`` (replaced, or appended)."""
    out = [str(c) for c in command]
    for i, arg in enumerate(out):
        if arg == flag and i + 1 < len(out):
            return [*out[:i + 1], value, *out[i + 2:]]
        if arg.startswith(flag + "="):
            return [*out[:i], f"{flag}={value}", *out[i + 1:]]
    return [*out, flag, value]


def service_identity(command: list[str]) -> str | None:
    """The identity a service's command runs as; None for a command that is not ours."""
    program = str(command[0])
    if program == "acs-server":
        return "server"
    if program == "acs-agent":
        return f"agent-{flag_value(command, '--agent') or DEFAULT_AGENT}"
    return PROGRAM_IDENTITY.get(program)


def read_services(compose: Path) -> dict[str, dict[str, Any]]:
    """The raw (not interpolated) services of a compose file."""
    try:
        document = yaml.safe_load(compose.read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise ComposeError(f"cannot read {compose}: {exc}") from None
    services = document.get("services") if isinstance(document, dict) else None
    if not services:
        raise ComposeError(f"{compose} defines no services")
    return services


class Mounts:
    """Paths of identity folders on the host, in the container, and in the configs."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder

    def config(self, identity: str) -> str:
        """The identity's config path as the processes see it (relative stays relative)."""
        return str(self.folder / identity / CONFIG_FILE)

    def volume(self, identity: str) -> str:
        """The read-only compose volume of one identity's folder."""
        path = self.folder / identity
        if path.is_absolute():
            return f"{path}:{path}:ro"
        return f"./{path}:{CONTAINER_WORKDIR}/{path}:ro"


def _server(service: dict[str, Any], mounts: Mounts,
            assignment: dict[str, list[str]]) -> dict[str, Any]:
    command = [tls(str(c)) for c in service["command"]]
    assign = [arg for agent, uavs in assignment.items()
              for arg in ("--assign", f"{agent}={','.join(uavs)}")]
    out: dict[str, Any] = {
        "command": [*command, *assign, "--zenoh-config", mounts.config("server")],
        "volumes": [*service.get("volumes", []), mounts.volume("server"),
                    mounts.volume("observer")]}
    test = (service.get("healthcheck") or {}).get("test")
    if isinstance(test, list) and test and test[0] == "CMD":
        out["healthcheck"] = {"test": [*(tls(str(t)) for t in test), "--zenoh-config",
                                       mounts.config("observer")]}
    return out


def _environment(service: dict[str, Any]) -> dict[str, Any]:
    environment = service.get("environment") or {}
    if isinstance(environment, list):
        environment = dict(str(item).split("=", 1) for item in environment)
    return dict(environment)


def _client(service: dict[str, Any], identity: str, mounts: Mounts) -> dict[str, Any]:
    connect = _environment(service).get("ACS_ZENOH_CONNECT")
    env = {"ZENOH_CONFIG": mounts.config(identity)}
    if connect:
        env["ACS_ZENOH_CONNECT"] = tls(str(connect))
    return {"environment": env,
            "volumes": [*service.get("volumes", []), mounts.volume(identity)]}


def _named_agents(name: str, service: dict[str, Any], mounts: Mounts,
                  agents: list[str]) -> dict[str, dict[str, Any]]:
    """An agent service flying ``agents`` instead of its own id: itself as the first (its
    command replaced), and a whole copy of it per other agent, named ``NAME-ID``."""
    out = {}
    for i, agent in enumerate(agents):
        command = with_flag(service["command"], "--agent", agent)
        secured = _client(service, f"agent-{agent}", mounts)
        if i == 0:
            out[name] = {"command": command, **secured}
            continue
        whole = copy.deepcopy(service)
        whole.pop("container_name", None)
        whole.update(command=command, volumes=secured["volumes"],
                     environment={**_environment(service), **secured["environment"]})
        out[f"{name}-{agent}"] = whole
    return out


def compose_override(compose: Path, folder: Path,
                     assignment: dict[str, list[str]] | None = None) -> dict[str, Any]:
    """The override document securing every service of ``compose`` with ``folder``'s files;
    servers reserve UAVs for agents as ``assignment`` says (agent -> UAV ids)."""
    mounts = Mounts(folder)
    named = list(assignment or {})
    services: dict[str, dict[str, Any]] = {}
    for name, service in read_services(compose).items():
        command = service.get("command")
        identity = service_identity(command) if isinstance(command, list) and command else None
        if identity is None:
            continue
        if identity == "server":
            services[name] = _server(service, mounts, assignment or {})
        elif identity.startswith("agent-") and named and \
                identity.removeprefix("agent-") not in named:
            services.update(_named_agents(name, service, mounts, named))
        else:
            services[name] = _client(service, identity, mounts)
    return {"services": services}


def compose_facts(compose: Path) -> tuple[list[str], list[str], list[str]]:
    """The sims, agent ids and server host names a compose file uses."""
    sims, agents, hosts = [], [], []
    for name, service in read_services(compose).items():
        command = [str(c) for c in service.get("command") or []]
        identity = service_identity(command) if command else None
        if identity is None:
            continue
        if (sim := flag_value(command, "--sim")) is not None:
            sims.append(sim)
        if identity.startswith("agent-"):
            agents.append(identity.removeprefix("agent-"))
        if identity == "server":
            hosts.append(name)
    return sims, agents, hosts


def write_override(path: Path, compose: Path, folder: Path,
                   assignment: dict[str, list[str]] | None = None) -> None:
    """Write the override of ``compose`` to ``path`` (``assignment``: as
    :func:`compose_override`)."""
    header = (f"# Runs the services of {compose.name} secured: TLS with client certificates, "
              "user/password\n# and access control per role (docs/security.md). Written by "
              f"acs-secure; use it as\n#   docker compose -f {compose.name} -f {path} up\n"
              f"#   acs-up -f {compose.name} -f {path}\n")
    path.write_text(header + yaml.safe_dump(compose_override(compose, folder, assignment),
                                            sort_keys=False, width=100))
