"""``acs-secure``: create (or rotate) the credentials and configs of a secured deployment.

    acs-secure init secure          # CA, a certificate and password per identity, the Zenoh
                                    # config of each, and secure/compose.secure.yaml
    acs-up -f compose.yaml -f secure/compose.secure.yaml      # the main job, secured
    acs-secure rotate secure        # new keys, certificates and passwords; same CA
    acs-secure rotate secure --new-ca
    acs-secure rotate secure --retire bravo   # agent bravo's identity and UAVs removed

``init`` reads ``--compose`` (default ``compose.yaml``, if there is one) for the sims, agent
ids and server host names to cover, adds those of ``--sim``, ``--agent`` and ``--host``, and
writes, in ``DIR``: a ``.gitignore`` that ignores everything in it (wherever ``DIR`` is, git
never takes its keys), ``deployment.json`` (what was asked, no secrets), ``ca/`` (the CA;
keep ``ca/key.pem`` offline), one folder per identity (``ca.pem``, ``cert.pem``,
``key.pem``, ``zenoh.json5``; the server's also ``users.txt``) and ``compose.secure.yaml``.
Private keys and files holding passwords are mode 0600. docs/security.md explains roles and
the threat model.
"""

from __future__ import annotations

import argparse
import json
import secrets
import shutil
import sys
from pathlib import Path
from typing import Any

from acs_bridge import keys
from acs_bridge.assignment import merge_assignments, parse_assignment
from launch.cli import command_parser
from launch.compose import ComposeError
from launch.secure import configs, pki
from launch.secure.override import compose_facts, write_override
from launch.secure.roles import Identity, access_control, agent_identity, identities

MANIFEST = "deployment.json"
"""What ``init`` was asked for (re-read by ``rotate``)."""
OVERRIDE = "compose.secure.yaml"
"""The compose override written next to the credentials."""
LOOPBACK = ["localhost", "127.0.0.1", "::1"]
"""Names every server certificate is valid for."""


class SecureError(ValueError):
    """A deployment folder that cannot be created or rotated as asked."""


def days(text: str) -> int:
    """argparse type: a validity in days, 1 to 36500."""
    if not text.isdigit() or not 1 <= int(text) <= 36500:
        raise argparse.ArgumentTypeError(f"must be a number of days from 1 to 36500, got {text}")
    return int(text)


def _manifest(args: argparse.Namespace) -> dict[str, Any]:
    assignment = merge_assignments([parse_assignment(a) for a in args.agent if "=" in a])
    sims, agents, hosts = list(args.sim), [a.partition("=")[0] for a in args.agent], \
        list(args.host)
    compose = args.compose
    if compose is None and not args.no_compose and Path("compose.yaml").is_file():
        compose = Path("compose.yaml")
    if compose is not None:
        found = compose_facts(compose)
        sims, agents, hosts = found[0] + sims, found[1] + agents, found[2] + hosts
    sims, agents = sorted(set(sims or ["default"])), sorted(set(agents or ["agent"]))
    for sim in sims:
        keys.check_id(sim)
    return {"format": 1, "sims": sims, "agents": agents,
            "hosts": list(dict.fromkeys([*LOOPBACK, *hosts])), "endpoint": args.endpoint,
            "days": args.days, "compose": None if compose is None else str(compose),
            "assignment": {a: list(u) for a, u in assignment.items()}}


def _ca(folder: Path, days: int, reuse: bool) -> tuple[pki.PrivateKey, Any]:
    """The deployment's CA: the one in ``folder/ca`` when ``reuse``, else a new one."""
    ca_dir = folder / "ca"
    if reuse:
        try:
            return pki.load_ca(ca_dir / configs.KEY_FILE, ca_dir / configs.CA_FILE)
        except (OSError, ValueError) as exc:
            raise SecureError(f"cannot read the CA in {ca_dir}: {exc}") from None
    ca_dir.mkdir(mode=0o700, parents=True, exist_ok=True)
    key, cert = pki.new_ca(f"acs-gateway CA ({folder.name})", days)
    pki.write_key(ca_dir / configs.KEY_FILE, key)
    pki.write_cert(ca_dir / configs.CA_FILE, cert)
    return key, cert


def _issue(folder: Path, identity: Identity, ca: tuple[pki.PrivateKey, Any],
           manifest: dict[str, Any]) -> str:
    """Key, certificate and CA copy of one identity; returns its new password."""
    home = folder / identity.name
    home.mkdir(mode=0o700, exist_ok=True)
    hosts = manifest["hosts"] if identity.role == "server" else []
    key, cert = pki.issue(*ca, identity.name, hosts, manifest["days"])
    pki.write_key(home / configs.KEY_FILE, key)
    pki.write_cert(home / configs.CERT_FILE, cert)
    shutil.copyfile(folder / "ca" / configs.CA_FILE, home / configs.CA_FILE)
    return secrets.token_urlsafe(24)


def check_manifest(manifest: dict[str, Any]) -> None:
    """SecureError when the assignment reserves UAVs for an agent that has no identity."""
    stray = sorted(set(manifest.get("assignment") or {}) - set(manifest["agents"]))
    if stray:
        raise SecureError(f"the assignment reserves UAVs for {', '.join(stray)}, which "
                          f"{'is' if len(stray) == 1 else 'are'} not among the agents "
                          f"{manifest['agents']}: retire an agent with 'acs-secure rotate DIR "
                          "--retire ID' (identity and UAVs together), or remove it from "
                          "\"assignment\" in deployment.json too")


def retire(folder: Path, manifest: dict[str, Any], agents: list[str]) -> None:
    """Remove ``agents`` from ``manifest`` (identity and assignment) and their folders."""
    unknown = sorted(set(agents) - set(manifest["agents"]))
    if unknown:
        raise SecureError(f"--retire {', '.join(unknown)}: not an agent of this deployment "
                          f"(its agents: {', '.join(manifest['agents'])})")
    manifest["agents"] = [a for a in manifest["agents"] if a not in agents]
    manifest["assignment"] = {a: u for a, u in (manifest.get("assignment") or {}).items()
                              if a not in agents}
    for agent in agents:
        shutil.rmtree(folder / agent_identity(agent).name, ignore_errors=True)


def build(folder: Path, manifest: dict[str, Any], reuse_ca: bool) -> list[Identity]:
    """Write every credential and config of ``manifest`` into ``folder``."""
    check_manifest(manifest)
    ca = _ca(folder, max(manifest["days"], 3650), reuse_ca)
    members = identities(manifest["agents"])
    passwords = {m.name: _issue(folder, m, ca, manifest) for m in members}
    acl = access_control(members, manifest["sims"])
    for member in members:
        home = folder / member.name
        if member.role == "server":
            config = configs.server_config(member, home, passwords[member.name],
                                           manifest["endpoint"], acl)
            configs.write_dictionary(home / configs.DICTIONARY_FILE,
                                     {m.name: passwords[m.name] for m in members
                                      if m.role != "server"})
        else:
            config = configs.client_config(member, home, passwords[member.name],
                                           manifest["endpoint"])
        configs.write_config(home / configs.CONFIG_FILE, member, config)
    if manifest["compose"] is not None:
        write_override(folder / OVERRIDE, Path(manifest["compose"]), folder,
                       manifest.get("assignment") or {})
    (folder / MANIFEST).write_text(json.dumps(manifest, indent=2) + "\n")
    return members


def init(args: argparse.Namespace) -> list[Identity]:
    """``acs-secure init``."""
    folder: Path = args.dir
    if (folder / MANIFEST).exists() and not args.force:
        raise SecureError(f"{folder} already holds a deployment: use 'acs-secure rotate "
                          f"{folder}', or init --force to replace everything")
    folder.mkdir(mode=0o700, parents=True, exist_ok=True)
    (folder / ".gitignore").write_text("# keys and passwords: never commit\n*\n")
    return build(folder, _manifest(args), reuse_ca=False)


def rotate(args: argparse.Namespace) -> list[Identity]:
    """``acs-secure rotate``."""
    folder: Path = args.dir
    try:
        manifest = json.loads((folder / MANIFEST).read_text())
    except (OSError, ValueError) as exc:
        raise SecureError(f"{folder} holds no deployment ({exc}); run acs-secure init") from None
    if args.days is not None:
        manifest["days"] = args.days
    if args.retire:
        retire(folder, manifest, args.retire)
    return build(folder, manifest, reuse_ca=not args.new_ca)


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface of ``acs-secure``."""
    p = command_parser("acs-secure", __doc__)
    sub = p.add_subparsers(dest="action", required=True)
    i = sub.add_parser("init", help="create a deployment's CA, credentials and configs")
    i.add_argument("dir", type=Path, help="folder to create (keep it out of version control)")
    i.add_argument("--compose", type=Path, default=None,
                   help="compose file to secure (default: compose.yaml, if there is one)")
    i.add_argument("--no-compose", action="store_true",
                   help="read no compose file and write no override")
    i.add_argument("--sim", action="append", default=[], help="a simulation id to cover")
    i.add_argument("--agent", action="append", default=[],
                   metavar="ID[=UAV,...]",
                   help="an agent id (acs-agent --agent) to make an identity for; with "
                   "=UAVs, the server reserves those UAVs for it (acs-server --assign)")
    i.add_argument("--host", action="append", default=[],
                   help="a host name or IP the server is reached at (its certificate's)")
    i.add_argument("--endpoint", default="tls/127.0.0.1:7447",
                   help="the server's endpoint written into the configs (flags and "
                   "ACS_ZENOH_* still win)")
    i.add_argument("--days", type=days, default=365, help="validity of the certificates")
    i.add_argument("--force", action="store_true", help="replace an existing deployment")
    r = sub.add_parser("rotate", help="new keys, certificates and passwords (same CA)")
    r.add_argument("dir", type=Path)
    r.add_argument("--new-ca", action="store_true", help="replace the CA as well")
    r.add_argument("--days", type=days, default=None,
                   help="validity of the new certificates")
    r.add_argument("--retire", action="append", default=[], metavar="ID",
                   help="remove agent ID: its identity, its folder and its reserved UAVs "
                   "(repeatable); every other identity gets new credentials as usual")
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``acs-secure``."""
    args = build_parser().parse_args(argv)
    try:
        members = init(args) if args.action == "init" else rotate(args)
    except (SecureError, ComposeError, ValueError, OSError) as exc:
        print(f"acs-secure: error: {exc}", file=sys.stderr)
        return 2
    for member in members:
        print(f"{member.role:9s} {member.name:20s} {args.dir / member.name / configs.CONFIG_FILE}")
    if (args.dir / OVERRIDE).exists():
        print(f"compose override: {args.dir / OVERRIDE}  (acs-up -f compose.yaml -f "
              f"{args.dir / OVERRIDE})")
    return 0


EXIT_CODES = {0: "the deployment was written",
              2: "bad flags, an existing deployment without --force, unusable input"}
"""What each exit status of ``acs-secure`` means."""


if __name__ == "__main__":
    sys.exit(main())
