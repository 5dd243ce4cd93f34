"""Reading ``compose.yaml`` into local process specs (what ``acs-up`` runs).

compose.yaml stays the one source of truth for the service graph: a service's command,
environment, health check, ``depends_on`` and profiles are taken as written; only host names
of other services are mapped to loopback (``tcp/server:7447`` -> ``tcp/127.0.0.1:7447``), so
is a container's "every interface" (``tcp/0.0.0.0:7447`` -> ``tcp/127.0.0.1:7447``: a
process on the host would otherwise serve plain TCP to the whole network) unless
``all_interfaces`` is asked for, and, on request, ports are remapped (so tests can run beside
a real deployment).

Several files merge as ``docker compose -f A -f B`` merges them (:func:`merge`): a later file's
service settings override an earlier one's (``acs-secure init`` writes such an override).

Like docker compose, the file is interpolated first (``${VAR}``, ``${VAR:-default}``,
``${VAR-default}``, ``${VAR:?message}``, ``$$``) from the project environment: the ``.env``
next to the file, overridden by the process environment (:func:`project_environment`).
Active profiles are those given (``--profile``), or else ``COMPOSE_PROFILES`` of that
environment (:func:`active_profiles`); ``*`` activates all. A service without ``profiles``
is always active; one with profiles only when one of them is active.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml


class ComposeError(ValueError):
    """A compose file this launcher cannot run, with the reason."""


@dataclass(frozen=True)
class HealthCheck:
    """A compose health check as a local command."""

    command: list[str]
    """The argv of the check; exit code 0 means healthy."""
    interval_s: float = 5.0
    """Seconds between tries."""
    retries: int = 3
    """Failed tries before the service is declared unhealthy."""
    start_period_s: float = 0.0
    """Seconds during which failures do not count."""


@dataclass(frozen=True)
class ServiceSpec:
    """One compose service, ready to run as a local process."""

    name: str
    """Service name."""
    command: list[str]
    """The argv, with host names and ports mapped."""
    environment: dict[str, str]
    """Extra environment variables, mapped likewise."""
    depends_on: dict[str, str] = field(default_factory=dict)
    """Service name -> condition (``service_started`` or ``service_healthy``)."""
    healthcheck: HealthCheck | None = None
    """How to tell the service is ready, if it says."""


def _duration(text: Any) -> float:
    """Compose durations like ``5s``, ``1m30s``, ``500ms`` -> seconds."""
    if isinstance(text, int | float):
        return float(text)
    parts = re.findall(r"(\d+(?:\.\d+)?)(ms|s|m|h)", str(text))
    if not parts:
        raise ComposeError(f"cannot read duration {text!r}")
    scale = {"ms": 0.001, "s": 1.0, "m": 60.0, "h": 3600.0}
    return sum(float(v) * scale[u] for v, u in parts)


ALL_INTERFACES = "0.0.0.0"
"""The address a container listens on; mapped to loopback unless all interfaces are asked."""


def _mapper(services: list[str], ports: dict[int, int], all_interfaces: bool = False):
    """A function rewriting service host names (and, unless ``all_interfaces``,
    :data:`ALL_INTERFACES`) to 127.0.0.1 and remapping ports."""
    names = list(services) if all_interfaces else [*services, ALL_INTERFACES]
    hosts = "|".join(re.escape(s) for s in sorted(names, key=len, reverse=True))
    host_re = re.compile(rf"(?<=/)(?:{hosts})(?=:\d)") if hosts else None

    def rewrite(text: str) -> str:
        if host_re is not None:
            text = host_re.sub("127.0.0.1", text)
        for old, new in ports.items():
            text = re.sub(rf":{old}\b", f":{new}", text)
        return text

    return rewrite


def _environment(raw: Any) -> dict[str, str]:
    if raw is None:
        return {}
    if isinstance(raw, list):
        return dict(item.split("=", 1) for item in raw)
    return {str(k): "" if v is None else str(v) for k, v in raw.items()}


def _depends(raw: Any) -> dict[str, str]:
    if raw is None:
        return {}
    if isinstance(raw, list):
        return {name: "service_started" for name in raw}
    return {name: (cond or {}).get("condition", "service_started") for name, cond in raw.items()}


def _healthcheck(raw: Any, rewrite) -> HealthCheck | None:
    if not raw or raw.get("disable"):
        return None
    test = raw.get("test")
    if not isinstance(test, list) or test[0] not in ("CMD", "CMD-SHELL"):
        raise ComposeError(f"health check test {test!r} must be a CMD or CMD-SHELL list")
    command = [rewrite(t) for t in test[1:]] if test[0] == "CMD" else ["sh", "-c", test[1]]
    return HealthCheck(command=command, interval_s=_duration(raw.get("interval", "5s")),
                       retries=int(raw.get("retries", 3)),
                       start_period_s=_duration(raw.get("start_period", "0s")))


def read_dotenv(path: Path) -> dict[str, str]:
    """``KEY=VALUE`` lines of an env file (``#`` comments, optional quotes); {} if absent."""
    if not path.exists():
        return {}
    values = {}
    for number, line in enumerate(path.read_text().splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        key, sep, value = line.removeprefix("export ").partition("=")
        if not sep or not re.fullmatch(r"[A-Za-z_]\w*", key.strip()):
            raise ComposeError(f"{path}:{number}: expected KEY=VALUE, got {line!r}")
        value = value.strip()
        if len(value) >= 2 and value[0] == value[-1] and value[0] in "\"'":
            value = value[1:-1]
        values[key.strip()] = value
    return values


def project_environment(path: Path, overrides: Mapping[str, str] | None = None
                        ) -> dict[str, str]:
    """Variables compose would interpolate ``path`` with: ``.env`` beside it, then the
    process environment on top, then ``overrides`` (``acs-up --env``)."""
    return {**read_dotenv(Path(path).parent / ".env"), **os.environ, **(overrides or {})}


def active_profiles(profiles: list[str] | None, env: Mapping[str, str]) -> set[str]:
    """The given profiles if any, else those of ``COMPOSE_PROFILES`` (comma-separated)."""
    chosen = profiles or env.get("COMPOSE_PROFILES", "").split(",")
    return {p.strip() for p in chosen if p.strip()}


_VARIABLE = re.compile(r"\$(?:(\$)|\{(\w+)(?:(:?[-?])([^}]*))?\}|(\w+))")


def interpolate(value: Any, env: Mapping[str, str]) -> Any:
    """``value`` (a parsed YAML tree) with compose's ``$`` substitutions applied."""
    if isinstance(value, dict):
        return {k: interpolate(v, env) for k, v in value.items()}
    if isinstance(value, list):
        return [interpolate(v, env) for v in value]
    if not isinstance(value, str):
        return value

    def substitute(match: re.Match) -> str:
        dollar, name, op, arg, bare = match.groups()
        if dollar:
            return "$"
        name = name or bare
        current = env.get(name)
        missing = current is None or (op is not None and op.startswith(":") and not current)
        if op is not None and op.endswith("?") and missing:
            raise ComposeError(f"variable {name} is required: {arg or 'not set'}")
        if op is not None and op.endswith("-") and missing:
            return arg
        return current or ""

    return _VARIABLE.sub(substitute, value)


ComposeFiles = Path | str | Sequence[Path | str]
"""One compose file, or several merged in order (the first one's folder is the project's)."""


def _files(path: ComposeFiles) -> list[Path]:
    return [Path(path)] if isinstance(path, Path | str) else [Path(p) for p in path]


def merge(base: Any, override: Any, key: str = "") -> Any:
    """``override`` merged over ``base`` as compose merges files, as far as acs-up needs:
    mappings merge key by key (an ``environment`` list counts as a mapping), any other value
    is replaced (compose also merges lists such as ``ports`` and ``volumes``, which acs-up
    does not use)."""
    if key == "environment":
        base, override = _environment(base), _environment(override)
    if not (isinstance(base, dict) and isinstance(override, dict)):
        return override
    out = dict(base)
    for name, value in override.items():
        out[name] = merge(base[name], value, name) if name in base else value
    return out


def load_document(path: ComposeFiles, env: Mapping[str, str] | None = None) -> dict[str, Any]:
    """The interpolated compose document of ``path`` (several files: merged in order; env:
    :func:`project_environment` of the first)."""
    files = _files(path)
    env = project_environment(files[0]) if env is None else env
    document: dict[str, Any] = {}
    for file in files:
        try:
            part = yaml.safe_load(file.read_text()) or {}
        except (OSError, yaml.YAMLError) as exc:
            raise ComposeError(f"cannot read {file}: {exc}") from None
        if not isinstance(part, dict):
            raise ComposeError(f"{file} is not a compose mapping")
        document = merge(document, interpolate(part, env))
    return document


def load_services(path: ComposeFiles, profiles: list[str] | None = None,
                  ports: dict[int, int] | None = None,
                  env: Mapping[str, str] | None = None,
                  all_interfaces: bool = False) -> list[ServiceSpec]:
    """The services of ``path`` (one file or several, merged) active for ``profiles`` (none
    given: ``COMPOSE_PROFILES``), in dependency order; ``env`` defaults to
    :func:`project_environment` of the first file. Listening on every interface stays so
    only with ``all_interfaces`` (else loopback)."""
    env = project_environment(_files(path)[0]) if env is None else env
    services = load_document(path, env).get("services") or {}
    if not services:
        raise ComposeError(f"{path} defines no services")
    chosen = active_profiles(profiles, env)
    active = {name: s for name, s in services.items()
              if not s.get("profiles") or "*" in chosen or set(s["profiles"]) & chosen}
    rewrite = _mapper(list(services), ports or {}, all_interfaces)
    specs: dict[str, ServiceSpec] = {}
    for name, s in active.items():
        command = s.get("command")
        if isinstance(command, str) or not command:
            raise ComposeError(f"service {name!r}: command must be a non-empty list")
        depends = _depends(s.get("depends_on"))
        for dep in depends:
            if dep not in services:
                raise ComposeError(f"service {name!r} depends on unknown service {dep!r}")
            if dep not in active:
                raise ComposeError(f"service {name!r} depends on {dep!r}, which is not in "
                                   f"the profiles {sorted(chosen)}")
        specs[name] = ServiceSpec(
            name=name, command=[rewrite(str(c)) for c in command],
            environment={k: rewrite(v) for k, v in _environment(s.get("environment")).items()},
            depends_on=depends, healthcheck=_healthcheck(s.get("healthcheck"), rewrite))
    return _ordered(specs)


def _ordered(specs: dict[str, ServiceSpec]) -> list[ServiceSpec]:
    """Topological order of ``depends_on``; a cycle is an error."""
    done: list[ServiceSpec] = []
    state: dict[str, str] = {}

    def visit(name: str, trail: tuple[str, ...]) -> None:
        if state.get(name) == "done":
            return
        if state.get(name) == "visiting":
            raise ComposeError(f"dependency cycle: {' -> '.join((*trail, name))}")
        state[name] = "visiting"
        for dep in specs[name].depends_on:
            visit(dep, (*trail, name))
        state[name] = "done"
        done.append(specs[name])

    for name in specs:
        visit(name, ())
    return done
