"""--zenoh-config / --zenoh-cfg / ZENOH_CONFIG: precedence, errors, every command, launchers."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import zenoh

from acs_bridge import session
from acs_bridge.session import free_loopback_endpoint, session_config
from acs_bridge.zenoh_config import (
    CONFIG_ENV,
    ZenohConfigError,
    ZenohOptions,
    parse_override,
    zenoh_options,
)
from launch.compose import load_services

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent


@pytest.fixture(autouse=True)
def _clean_env(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in (CONFIG_ENV, session.LISTEN_ENV, session.CONNECT_ENV):
        monkeypatch.delenv(name, raising=False)


def as_dict(config: zenoh.Config) -> dict:
    return json.loads(str(config))


def get(config: zenoh.Config, key: str) -> object:
    return json.loads(config.get_json(key))


def old_session_config(mode: str, listen: str | None = None, connect: str | None = None
                       ) -> zenoh.Config:
    """What session_config built before Zenoh configs could be passed (the reference)."""
    config = zenoh.Config()
    config.insert_json5("mode", json.dumps(mode))
    config.insert_json5("scouting/multicast/enabled", "false")
    if mode == "router" or listen is not None:
        config.insert_json5("listen/endpoints", json.dumps(
            [listen or os.environ.get(session.LISTEN_ENV) or session.DEFAULT_ENDPOINT]))
    if connect is not None or (mode != "router" and (mode == "client" or
                                                      os.environ.get(session.CONNECT_ENV))):
        config.insert_json5("connect/endpoints", json.dumps(
            [connect or os.environ.get(session.CONNECT_ENV) or session.DEFAULT_ENDPOINT]))
    return config


@pytest.mark.parametrize(("mode", "listen", "connect", "env"), [
    ("router", None, None, {}), ("router", "tcp/0.0.0.0:1", "tcp/h:2", {}),
    ("router", None, None, {"ACS_ZENOH_LISTEN": "tcp/1.2.3.4:5", "ACS_ZENOH_CONNECT": "tcp/x:1"}),
    ("client", None, None, {}), ("client", None, "tcp/h:3", {}),
    ("client", None, None, {"ACS_ZENOH_CONNECT": "tcp/h:4"}),
    ("peer", None, None, {}), ("peer", None, None, {"ACS_ZENOH_CONNECT": "tcp/h:5"}),
])
def test_nothing_passed_gives_exactly_the_old_config(
        mode: str, listen: str | None, connect: str | None, env: dict[str, str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    for key, value in env.items():
        monkeypatch.setenv(key, value)
    assert as_dict(session_config(mode, listen, connect)) == \
        as_dict(old_session_config(mode, listen, connect))
    assert not ZenohOptions().active


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_file_then_gateway_then_overrides(tmp_path: Path,
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    file = write(tmp_path / "z.json5", """{ // a user's file
        mode: "peer", connect: { endpoints: ["tcp/10.0.0.1:1"] },
        listen: { endpoints: ["tcp/10.0.0.2:2"] },
        scouting: { multicast: { enabled: true } }, transport: { unicast: { max_sessions: 7 } },
    }""")
    opts = ZenohOptions(file=file)
    client = session_config("client", zenoh_options=opts)
    assert get(client, "mode") == "client"                        # the gateway's mode
    assert get(client, "scouting/multicast/enabled") is False      # scouting off
    assert get(client, "connect/endpoints") == ["tcp/10.0.0.1:1"]  # the file's, none given
    assert get(client, "transport/unicast/max_sessions") == 7      # the rest of the file
    router = session_config("router", zenoh_options=opts)
    assert get(router, "listen/endpoints") == ["tcp/10.0.0.2:2"]
    assert get(router, "connect/endpoints") == ["tcp/10.0.0.1:1"]   # never from the env
    monkeypatch.setenv(session.CONNECT_ENV, "tcp/10.0.0.3:3")
    assert get(session_config("client", zenoh_options=opts), "connect/endpoints") == \
        ["tcp/10.0.0.3:3"]                                         # env over file
    assert get(session_config("client", connect="tcp/10.0.0.4:4", zenoh_options=opts),
               "connect/endpoints") == ["tcp/10.0.0.4:4"]          # flag over env
    over = ZenohOptions(file=file, overrides=(("mode", '"peer"'),
                                              ("connect/endpoints", '["tcp/10.0.0.5:5"]')))
    last = session_config("client", connect="tcp/10.0.0.4:4", zenoh_options=over)
    assert get(last, "mode") == "peer"                             # overrides: last word
    assert get(last, "connect/endpoints") == ["tcp/10.0.0.5:5"]


def test_defaults_fill_what_the_file_leaves_unset(tmp_path: Path) -> None:
    opts = ZenohOptions(file=write(tmp_path / "z.json5", "{ queries_default_timeout: 1234 }"))
    assert get(session_config("router", zenoh_options=opts), "listen/endpoints") == \
        [session.DEFAULT_ENDPOINT]
    client = session_config("client", zenoh_options=opts)
    assert get(client, "connect/endpoints") == [session.DEFAULT_ENDPOINT]
    assert get(client, "queries_default_timeout") == 1234


def test_zenoh_config_env_is_honoured_and_the_flag_wins(tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    env_file = write(tmp_path / "env.json5", "{ queries_default_timeout: 111 }")
    flag_file = write(tmp_path / "flag.json5", "{ queries_default_timeout: 222 }")
    monkeypatch.setenv(CONFIG_ENV, str(env_file))
    assert ZenohOptions().active
    assert get(session_config("client"), "queries_default_timeout") == 111
    assert get(session_config("client", zenoh_options=ZenohOptions(file=flag_file)),
               "queries_default_timeout") == 222
    assert ZenohOptions(file=flag_file).argv() == ["--zenoh-config", str(flag_file)]


def test_bad_input_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(ZenohConfigError, match="does not exist"):
        session_config("client", zenoh_options=ZenohOptions(file=tmp_path / "none.json5"))
    broken = write(tmp_path / "broken.json5", "{ mode: ")
    with pytest.raises(ZenohConfigError, match=r"cannot read Zenoh config file .*broken"):
        session_config("client", zenoh_options=ZenohOptions(file=broken))
    unknown = write(tmp_path / "unknown.json5", "{ bogus: 1 }")
    with pytest.raises(ZenohConfigError, match="unknown field `bogus`") as info:
        session_config("client", zenoh_options=ZenohOptions(file=unknown))
    assert ".rs:" not in str(info.value)                  # no Rust source locations
    with pytest.raises(ZenohConfigError, match="--zenoh-cfg nope/x:1"):
        session_config("client", zenoh_options=ZenohOptions(overrides=(("nope/x", "1"),)))
    with pytest.raises(ZenohConfigError, match="mode"):
        session_config("client", zenoh_options=ZenohOptions(overrides=(("mode", "bogus"),)))
    for bad in ("novalue", "key:", ":1", "bad key:1"):
        with pytest.raises(argparse.ArgumentTypeError, match="KEY:VALUE"):
            parse_override(bad)
    assert parse_override("transport/link/tls/enable_mtls: true") == \
        ("transport/link/tls/enable_mtls", "true")


def run(*argv: str, **kwargs: object) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *argv], capture_output=True, text=True, timeout=60,
                          **kwargs)


def test_commands_refuse_bad_zenoh_input_without_a_traceback(tmp_path: Path) -> None:
    missing = str(tmp_path / "missing.json5")
    broken = str(write(tmp_path / "broken.json5", "{ mode: "))
    for argv, code, message in [
        (["-m", "acs_bridge.health", "--zenoh-config", missing, "--connect-timeout", "1"], 1,
         "does not exist"),
        (["-m", "apps.router", "--zenoh-config", broken, "--listen",
          free_loopback_endpoint()], 2, "cannot read Zenoh config file"),
        (["-m", "acs_bridge.health", "--zenoh-cfg", "no-colon"], 2, "KEY:VALUE"),
    ]:
        result = run(*argv)
        assert result.returncode == code, result.stderr
        assert message in result.stderr and "Traceback" not in result.stderr, result.stderr


def _help_of(main: object, capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit) as exit_info:
        main(["--help"])  # type: ignore[operator]
    assert exit_info.value.code == 0
    return capsys.readouterr().out


def test_every_command_takes_the_zenoh_flags(capsys: pytest.CaptureFixture[str]) -> None:
    from acs_bridge import health
    from apps import agent, demo, eval, evaluator, router, server, train, trainer, up, viz
    from apps import bench as acs_bench
    from bench import pingpong
    for module in (server, router, health, agent, evaluator, trainer, viz, demo, eval, train,
                   acs_bench, pingpong, up):
        text = _help_of(module.main, capsys)
        assert "--zenoh-config FILE" in text and "--zenoh-cfg KEY:VALUE" in text, module


def test_launchers_pass_the_options_to_every_child(tmp_path: Path) -> None:
    from agents.learn.overrides import resolve
    from apps import train
    from launch.stack import Stack
    args = train.build_parser().parse_args(["--zenoh-config", "z.json5",
                                            "--zenoh-cfg", "queries_default_timeout:5"])
    forwarded = ["--zenoh-config", str(Path("z.json5").absolute()),
                 "--zenoh-cfg", "queries_default_timeout:5"]
    stack = Stack("train", zenoh_options(args).argv(), endpoint="tcp/127.0.0.1:1")
    commands = train.child_commands(args, stack, tmp_path, resolve("maddpg", {}))
    assert set(commands) == {"server", "trainer", "agent"}
    for name, command in commands.items():
        text = " ".join(command)
        assert " ".join(forwarded) in text, name


def test_acs_up_adds_the_options_to_commands_and_health_checks(tmp_path: Path) -> None:
    check = "import sys; sys.exit(0 if sys.argv[-1] == 'queries_default_timeout:5' else 3)"
    (tmp_path / "compose.yaml").write_text(json.dumps({"services": {
        "first": {"command": ["python", "-c", "import signal; signal.pause()"],
                  "healthcheck": {"test": ["CMD", "python", "-c", check],
                                  "interval": "1s", "retries": 1}},
        "probe": {"command": ["python", "-c", check],
                  "depends_on": {"first": {"condition": "service_healthy"}}},
    }}))
    result = subprocess.run([str(BIN / "acs-up"), "--until", "probe", "--zenoh-cfg",
                             "queries_default_timeout:5"], cwd=tmp_path, capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "first is healthy" in result.stdout


def test_compose_files_merge_as_docker_compose_merges_them(tmp_path: Path) -> None:
    base = tmp_path / "compose.yaml"
    base.write_text(json.dumps({"services": {
        "a": {"command": ["acs-agent"], "environment": ["X=1", "Y=2"], "profiles": ["p"]},
        "b": {"command": ["acs-viz"]}}}))
    extra = tmp_path / "more.yaml"
    extra.write_text(json.dumps({"services": {
        "a": {"command": ["acs-agent", "--sim", "s"], "environment": {"Y": "3", "Z": "4"}}}}))
    (a, ) = [s for s in load_services([base, extra], ["p"]) if s.name == "a"]
    assert a.command == ["acs-agent", "--sim", "s"]
    assert a.environment == {"X": "1", "Y": "3", "Z": "4"}
