"""A secured deployment (acs-secure) holds: a real TLS router process, real sessions, real keys.

The server runs as its own process with the server identity's config; every other session
opens its own mTLS link to it with an identity's config (the router enforces the access
control per link, whichever process holds the other end). Nothing waits on a sleep: a denied
message is shown to be gone because a later, allowed message on the same link (Zenoh keeps a
link's order) gets through, or because the state it would have changed has not changed.

A Zenoh client only sends a publication where it knows of a matching subscriber, and the
deployment's rules tell no one of the frame or weights subscriptions: a stock client cannot
even try to spoof them. A hostile client need not be so polite, so the server here also tells
every identity of every subscription and queryable (:func:`blind_publishers`): what it sends
is then refused by the router itself.
"""

from __future__ import annotations

import json
import queue
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
import zenoh

from acs_bridge import keys
from acs_bridge.client import Client
from acs_bridge.messages import Command, frame_from_bytes, reset_request
from acs_bridge.schema import ProtocolError
from acs_bridge.session import (
    RouterUnreachableError,
    SessionRefusedError,
    free_loopback_endpoint,
    open_client,
)
from acs_bridge.zenoh_config import ZenohOptions
from apps import secure as cli
from launch.procs import module, running
from launch.secure import configs

pytestmark = pytest.mark.e2e

SIM = "sec"
UAVS = ("uav_0", "uav_1", "uav_2")
WAIT_S = 20.0
"""Deadline of every awaited event."""
DENIED_QUERY_S = 1.0
"""How long a query the router drops is given to (not) be answered."""
HONEST_V, HOSTILE_V = 30.0, 12.0
"""Speeds of the legitimate agent's commands and of the forged ones."""


def init(folder: Path, *extra: str) -> Path:
    """A deployment for sim ``sec`` with agents alpha and bravo, written by acs-secure."""
    assert cli.main(["init", str(folder), "--no-compose", "--sim", SIM, "--agent", "alpha",
                     "--agent", "bravo", *extra]) == 0
    return folder


def read_json5(path: Path) -> dict:
    """An acs-secure config (JSON after ``//`` comment lines)."""
    return json.loads("".join(line for line in path.read_text().splitlines(keepends=True)
                              if not line.startswith("//")))


def blind_publishers(folder: Path) -> Path:
    """The server config plus one rule: every identity learns of every declaration."""
    config = read_json5(folder / "server" / configs.CONFIG_FILE)
    acl = config["access_control"]
    acl["rules"].append({"id": "test: tell all", "permission": "allow", "flows": ["egress"],
                         "messages": ["declare_subscriber", "declare_queryable"],
                         "key_exprs": ["acs/**"]})
    for policy in acl["policies"]:
        policy["rules"].append("test: tell all")
    path = folder / "server-blind.json5"
    path.write_text(json.dumps(config))
    return path


def options(folder: Path, identity: str, *overrides: tuple[str, str]) -> ZenohOptions:
    return ZenohOptions(file=folder / identity / configs.CONFIG_FILE, overrides=overrides)


@pytest.fixture(scope="module")
def secure(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return init(tmp_path_factory.mktemp("deploy") / "secure")


def serve(folder: Path, config: Path) -> Iterator[str]:
    """Run a secured lockstep server until the block ends; yields its endpoint."""
    endpoint = free_loopback_endpoint("tls")
    argv = module("apps.server", "--listen", endpoint, "--sim", SIM, "--agents", "3",
                  "--command-timeout", "60", "--log-level", "WARNING", "--zenoh-config",
                  str(config))
    with running(argv):
        with Client(sim=SIM, connect=endpoint, agent="probe", timeout_s=WAIT_S,
                    commands=False, zenoh_options=options(folder, "observer")):
            pass  # the server answers info: it is up
        yield endpoint


@pytest.fixture(scope="module")
def server(secure: Path) -> Iterator[str]:
    yield from serve(secure, blind_publishers(secure))


@pytest.fixture
def connect(secure: Path, server: str) -> Iterator[Callable[..., zenoh.Session]]:
    """Open a session as an identity; all are closed at teardown."""
    opened: list[zenoh.Session] = []

    def open_as(identity: str) -> zenoh.Session:
        opened.append(open_client(server, WAIT_S, options(secure, identity)))
        return opened[-1]

    yield open_as
    for session in opened:
        session.close()


@pytest.fixture
def bravo(secure: Path, server: str) -> Iterator[Client]:
    """Agent bravo, flying every UAV, joined at the server's current tick."""
    with Client(sim=SIM, connect=server, agent="bravo", timeout_s=WAIT_S,
                zenoh_options=options(secure, "agent-bravo")) as client:
        client.fetch_latest()
        yield client


def forged(agent: str, tick: int, speed: float = HOSTILE_V) -> bytes:
    """A valid command for every UAV, as ``agent`` would send it."""
    return Command(agent=agent, tick=tick, uavs=UAVS, velocity=np.full((1, 3), speed),
                   direction=np.tile([1.0, 0.0, 0.0], (1, 3, 1))).to_bytes(SIM)


def barrier(session: zenoh.Session) -> None:
    """One allowed round trip: the router has handled all ``session`` sent before."""
    assert any(r.ok is not None for r in session.get(keys.info(SIM), timeout=WAIT_S))


def honest_step(client: Client) -> np.ndarray:
    """Step with :data:`HONEST_V`; the speeds the server applied."""
    tick = client.latest.tick
    frame = client.step(np.full((1, 3), HONEST_V), np.tile([1.0, 0.0, 0.0], (1, 3, 1)))
    assert frame.tick == tick + 1
    return frame.applied_velocity


def test_the_installed_zenoh_takes_every_key_acs_secure_writes(secure: Path) -> None:
    for identity in ("server", "agent-alpha", "trainer", "observer", "operator"):
        path = secure / identity / configs.CONFIG_FILE
        assert path.stat().st_mode & 0o077 == 0                 # holds a password
        assert (secure / identity / configs.KEY_FILE).stat().st_mode & 0o077 == 0
        loaded = zenoh.Config.from_file(str(path))
        written = read_json5(path)
        for key in ("transport/link/tls", "transport/auth/usrpwd", "transport/link/protocols"):
            section = written
            for part in key.split("/"):
                section = section[part]
            got = json.loads(loaded.get_json(key))
            if isinstance(got, dict):    # Zenoh lists every key of a section, unset: null
                got = {k: v for k, v in got.items() if v is not None}
            assert got == section, key
    server = zenoh.Config.from_file(str(secure / "server" / configs.CONFIG_FILE))
    acl = json.loads(server.get_json("access_control"))
    assert acl["enabled"] and acl["default_permission"] == "deny"
    assert {s["id"] for s in acl["subjects"]} == {"agent-alpha", "agent-bravo", "trainer",
                                                 "observer", "operator"}


@pytest.mark.parametrize("case", ["no config", "plain tcp", "no client certificate",
                                  "no password", "wrong password", "another CA"])
def test_a_session_without_the_credentials_cannot_connect(
        case: str, secure: Path, server: str, tmp_path: Path) -> None:
    tls = "transport/link/tls"
    opts, endpoint = {
        "no config": (ZenohOptions(), server),
        "plain tcp": (ZenohOptions(overrides=(("transport/link/protocols", '["tcp"]'),)),
                      server.replace("tls/", "tcp/")),
        "no client certificate": (options(secure, "observer", (f"{tls}/connect_certificate",
                                                               "null"),
                                          (f"{tls}/connect_private_key", "null")), server),
        "no password": (options(secure, "observer", ("transport/auth/usrpwd/user", "null"),
                                ("transport/auth/usrpwd/password", "null")), server),
        "wrong password": (options(secure, "observer",
                                   ("transport/auth/usrpwd/password", '"guess"')), server),
        "another CA": (options(init(tmp_path / "other"), "observer"), server),
    }[case]
    started = time.monotonic()
    with pytest.raises(RouterUnreachableError) as refused:
        open_client(endpoint, timeout_s=2.0, zenoh_options=opts).close()
    if opts.active:   # with a config, a reachable router's refusal ends the wait at once
        assert isinstance(refused.value, SessionRefusedError)
        assert time.monotonic() - started < 2.0


def test_a_wrong_password_is_a_clear_error_of_the_command(secure: Path, server: str) -> None:
    result = subprocess.run(
        [sys.executable, "-m", "acs_bridge.health", "--sim", SIM, "--connect", server,
         "--zenoh-config", str(secure / "observer" / configs.CONFIG_FILE),
         "--zenoh-cfg", 'transport/auth/usrpwd/password:"guess"'],
        capture_output=True, text=True, timeout=60)
    assert result.returncode == 1
    assert "refused this session" in result.stderr and "password" in result.stderr
    assert "Traceback" not in result.stderr


def test_only_an_agent_commands_and_only_on_its_own_key(connect: Callable[..., zenoh.Session],
                                                        bravo: Client) -> None:
    for identity in ("observer", "trainer", "operator", "agent-alpha"):
        attacker = connect(identity)
        tick = bravo.latest.tick
        attacker.put(keys.command(SIM, "bravo"), forged("bravo", tick))
        own = identity.removeprefix("agent-")
        if identity == "agent-alpha":    # its own key is allowed: forge on others' only
            own = "charlie"
        attacker.put(keys.command(SIM, own), forged(own, tick))
        barrier(attacker)
        assert np.all(honest_step(bravo) == HONEST_V), identity
    alpha = connect("agent-alpha")       # and the rules do let an agent command, on its key:
    tick = bravo.latest.tick             # the server gets it, and refuses it only because
    alpha.put(keys.command(SIM, "alpha"), forged("alpha", tick, speed=20.0))  # bravo owns
    barrier(alpha)                       # the UAVs (protocol version 2, section 6.5)
    frame = bravo.step(np.full((1, 3), HONEST_V), np.tile([1.0, 0.0, 0.0], (1, 3, 1)))
    assert [(e["agent"], e["owner"]) for e in frame.state.events
            if e["kind"] == "owner_conflict"] == [("alpha", "bravo")]


def test_only_the_operator_resets(connect: Callable[..., zenoh.Session],
                                  bravo: Client) -> None:
    honest_step(bravo)
    for identity in ("observer", "trainer", "agent-alpha"):
        replies = list(connect(identity).get(keys.reset(SIM), payload=reset_request(7),
                                             timeout=DENIED_QUERY_S))
        assert not [r for r in replies if r.ok is not None], identity
    assert bravo.latest.tick > 0
    honest_step(bravo)                    # no reset happened: the ticks go on
    replies = list(connect("operator").get(keys.reset(SIM), payload=reset_request(7),
                                           timeout=WAIT_S))
    assert frame_from_bytes(replies[0].ok.payload.to_bytes()).tick == 0
    assert bravo.fetch_latest().tick == 0


def _collect(session: zenoh.Session, key: str) -> queue.SimpleQueue[bytes]:
    inbox: queue.SimpleQueue[bytes] = queue.SimpleQueue()
    session.declare_subscriber(key, lambda s: inbox.put(s.payload.to_bytes()))
    return inbox


def _until(inbox: queue.SimpleQueue[bytes], done: Callable[[bytes], bool],
           retry: Callable[[], None] | None = None) -> list[bytes]:
    """Everything received up to and including the first payload that is ``done``."""
    seen: list[bytes] = []
    deadline = time.monotonic() + WAIT_S
    while True:
        if retry is not None:
            retry()
        try:
            seen.append(inbox.get(timeout=0.2 if retry else max(0.0, deadline -
                                                                   time.monotonic())))
        except queue.Empty:
            assert time.monotonic() < deadline, f"not received within {WAIT_S}s: {seen}"
            continue
        if done(seen[-1]):
            return seen


def _tick(payload: bytes) -> int | None:
    """The tick of a frame; None for anything that is not one (a spoof)."""
    try:
        return frame_from_bytes(payload).tick
    except ProtocolError:
        return None


def test_spoofed_frames_and_weights_never_reach_a_consumer(
        connect: Callable[..., zenoh.Session], bravo: Client) -> None:
    watcher = connect("observer")   # observers read monitor; the lossless frame key is agents'
    frames, monitor = _collect(bravo.session, keys.frame(SIM)), _collect(watcher,
                                                                         keys.monitor(SIM))
    weights = _collect(bravo.session, keys.weights(SIM))
    barrier(watcher)
    for identity in ("agent-alpha", "observer", "operator", "trainer"):
        attacker = connect(identity)
        for key in (keys.frame(SIM), keys.monitor(SIM), keys.error(SIM)):
            attacker.put(key, b"spoof")
        if identity != "trainer":         # the one identity that may publish weights
            attacker.put(keys.weights(SIM), b"spoof")
        barrier(attacker)
    tick = bravo.latest.tick
    honest_step(bravo)
    for inbox in (frames, monitor):
        seen = _until(inbox, lambda p: _tick(p) in (None, tick + 1))
        assert _tick(seen[-1]) == tick + 1, seen[-1]
    trainer = connect("trainer")
    seen = _until(weights, lambda p: p in (b"spoof", b"genuine"),
                  retry=lambda: trainer.put(keys.weights(SIM), b"genuine"))
    assert seen[-1] == b"genuine"


def test_no_one_else_can_answer_for_the_server_or_the_trainer(
        connect: Callable[..., zenoh.Session], bravo: Client) -> None:
    impostor = connect("observer")
    fakes = [impostor.declare_queryable(key, lambda q: q.reply(q.key_expr, b"fake"))
             for key in (keys.info(SIM), keys.latest(SIM), keys.weights(SIM))]
    barrier(impostor)
    for key in (keys.info(SIM), keys.latest(SIM)):
        replies = [r.ok.payload.to_bytes() for r in bravo.session.get(key, timeout=WAIT_S)
                   if r.ok is not None]
        assert replies and b"fake" not in replies, key
    weights = list(bravo.session.get(keys.weights(SIM), timeout=DENIED_QUERY_S))
    assert not [r for r in weights if r.ok is not None]   # no trainer: no answer at all
    for fake in fakes:
        fake.undeclare()


def test_the_admin_space_is_the_operators_only(connect: Callable[..., zenoh.Session]) -> None:
    def foreign(identity: str) -> list[str]:
        session = connect(identity)
        own = f"@/{session.zid()}"
        return [str(r.ok.key_expr) for r in session.get("@/**", timeout=DENIED_QUERY_S * 2)
                if r.ok is not None and not str(r.ok.key_expr).startswith(own)]

    for identity in ("observer", "trainer", "agent-alpha"):
        assert foreign(identity) == [], identity
    assert any("/router" in key for key in foreign("operator"))


def test_rotation_replaces_every_credential(tmp_path: Path) -> None:
    folder = init(tmp_path / "secure")
    old = read_json5(folder / "observer" / configs.CONFIG_FILE)
    old_ca = (folder / "ca" / configs.CA_FILE).read_bytes()
    stale = tmp_path / "stale.json5"
    stale.write_text(json.dumps(old))
    assert cli.main(["rotate", str(folder)]) == 0
    new = read_json5(folder / "observer" / configs.CONFIG_FILE)
    assert new["transport"]["auth"]["usrpwd"]["password"] != \
        old["transport"]["auth"]["usrpwd"]["password"]
    assert (folder / "ca" / configs.CA_FILE).read_bytes() == old_ca    # same CA
    assert cli.main(["init", str(folder)]) == 2                        # no silent overwrite
    assert cli.main(["rotate", str(tmp_path / "nothing")]) == 2
    assert (folder / ".gitignore").read_text().splitlines()[-1] == "*"  # never committed
    for endpoint in serve(folder, folder / "server" / configs.CONFIG_FILE):
        with pytest.raises(SessionRefusedError):
            open_client(endpoint, 2.0, ZenohOptions(file=stale)).close()
        open_client(endpoint, WAIT_S, options(folder, "observer")).close()
