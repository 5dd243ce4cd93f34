"""compose.yaml is valid, its graph is sound, and its services run as local processes."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from acs_bridge.session import free_loopback_endpoint
from agents.learn.checkpoint import load_checkpoint
from launch.compose import ComposeError, interpolate, load_services

pytestmark = pytest.mark.e2e  # every test here starts real processes

ROOT = Path(__file__).resolve().parent.parent
COMPOSE = ROOT / "compose.yaml"
BIN = Path(sys.executable).parent
MAIN = {"server", "agent", "evaluator", "visualiser"}
TRAIN = {"train-server", "trainer", "train-agent"}
EVAL = {"eval-server", "eval-agent", "eval-evaluator"}
DIS = {"dis"}


def _copy_project(workdir: Path) -> None:
    """compose.yaml and its .env, as a user's checkout has them."""
    for name in ("compose.yaml", ".env"):
        shutil.copy(ROOT / name, workdir / name)


@pytest.mark.parametrize(("profiles", "env", "expected"), [
    (None, {}, MAIN),                                    # .env: COMPOSE_PROFILES=main
    (["train"], {}, TRAIN),                              # --profile replaces COMPOSE_PROFILES
    (["eval"], {}, EVAL),
    (["train", "eval"], {}, TRAIN | EVAL),
    (None, {"COMPOSE_PROFILES": "train"}, TRAIN),        # the shell's value wins over .env
    (["main", "dis"], {}, MAIN | DIS),                   # the battle as DIS PDUs too
    (["*"], {}, MAIN | TRAIN | EVAL | DIS),
])
def test_profiles_select_services_as_docker_compose_does(
        profiles: list[str] | None, env: dict[str, str], expected: set[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("COMPOSE_PROFILES", raising=False)
    for key, value in env.items():
        monkeypatch.setenv(key, value)
    assert {s.name for s in load_services(COMPOSE, profiles)} == expected


def test_interpolation_follows_compose_rules() -> None:
    env = {"A": "1", "EMPTY": ""}
    assert interpolate(["${A}", "$A", "${B:-d}", "${EMPTY:-d}", "${EMPTY-d}", "$$A",
                        {"k": "x${A}y"}], env) == ["1", "1", "d", "d", "", "$A", {"k": "x1y"}]
    with pytest.raises(ComposeError, match="B is required"):
        interpolate("${B:?}", env)
    trainer = next(s for s in load_services(COMPOSE, ["train"], env={
        "ACS_TRAIN_MINUTES": "2", "ACS_TRAIN_SET": "batch_size=8"}) if s.name == "trainer")
    assert trainer.command[trainer.command.index("--minutes") + 1] == "2"
    assert trainer.environment["ACS_TRAIN_SET"] == "batch_size=8"
    assert trainer.environment["ACS_ZENOH_CONNECT"] == "tcp/127.0.0.1:7447"


def test_compose_is_valid_against_the_compose_spec() -> None:
    result = subprocess.run([str(BIN / "check-jsonschema"), "--builtin-schema",
                             "vendor.compose-spec", str(COMPOSE)], capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr


def test_depends_on_names_services_and_commands_exist() -> None:
    document = yaml.safe_load(COMPOSE.read_text())
    names = set(document["services"])
    for service in document["services"].values():
        assert set(service.get("depends_on") or {}) <= names
    scripts = {line.split("=")[0].strip() for line in
               (ROOT / "pyproject.toml").read_text().split("[project.scripts]")[1]
               .split("\n\n")[0].splitlines()[1:]}
    for spec in load_services(COMPOSE, profiles=["*"]):
        assert spec.command[0] in scripts, spec.command
        assert shutil.which(spec.command[0], path=str(BIN)), spec.command[0]


def test_loader_maps_hosts_and_ports_and_orders_dependencies() -> None:
    services = load_services(COMPOSE, ports={7447: 17447})
    order = [s.name for s in services]
    assert order.index("server") < order.index("agent")
    agent = next(s for s in services if s.name == "agent")
    assert agent.environment["ACS_ZENOH_CONNECT"] == "tcp/127.0.0.1:17447"
    server = next(s for s in services if s.name == "server")
    assert "tcp/127.0.0.1:17447" in server.command   # a container's 0.0.0.0: loopback here
    assert server.healthcheck is not None and "tcp/127.0.0.1:17447" in \
        server.healthcheck.command
    everywhere = load_services(COMPOSE, ports={7447: 17447}, all_interfaces=True)
    assert "tcp/0.0.0.0:17447" in next(s for s in everywhere if s.name == "server").command


def test_loader_refuses_broken_graphs(tmp_path: Path) -> None:
    bad = tmp_path / "compose.yaml"
    bad.write_text("services:\n  a:\n    command: [x]\n    depends_on: [b]\n")
    with pytest.raises(ComposeError, match="unknown service 'b'"):
        load_services(bad)
    bad.write_text("services:\n  a:\n    command: [x]\n    depends_on: [b]\n"
                   "  b:\n    command: [y]\n    depends_on: [a]\n")
    with pytest.raises(ComposeError, match="cycle"):
        load_services(bad)


def test_acs_up_runs_the_default_profile_until_the_evaluator_is_done(tmp_path: Path) -> None:
    workdir = tmp_path / "deploy"
    workdir.mkdir()
    _copy_project(workdir)
    port = free_loopback_endpoint().rsplit(":", 1)[1]
    env = {k: v for k, v in os.environ.items() if k != "COMPOSE_PROFILES"}
    result = subprocess.run([str(BIN / "acs-up"), "--port", f"7447={port}", "--until",
                             "evaluator"], cwd=workdir, capture_output=True, text=True,
                            timeout=300, env=env)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    for name in ("server", "agent", "evaluator", "visualiser"):
        assert f"started {name}" in result.stdout
    assert "server is healthy" in result.stdout
    report = json.loads((workdir / "runs" / "compose-eval.json").read_text())
    assert report["episodes"] == 20
    assert (workdir / "runs" / "compose.rrd").stat().st_size > 0


def test_acs_up_train_profile_trains_and_leaves_a_checkpoint(tmp_path: Path) -> None:
    workdir = tmp_path / "deploy"
    workdir.mkdir()
    _copy_project(workdir)
    port = free_loopback_endpoint().rsplit(":", 1)[1]
    overrides = {"ACS_TRAIN_MINUTES": "0.15", "ACS_TRAIN_ALGO": "maddpg", "ACS_TRAIN_WORLDS": "4",
                 "ACS_TRAIN_SET": "warmup_steps=100,batch_size=32,buffer_size=2000"}
    result = subprocess.run([str(BIN / "acs-up"), "--profile", "train", "--port",
                             f"7447={port}", "--until", "trainer",
                             *(x for k, v in overrides.items() for x in ("--env", f"{k}={v}"))],
                            cwd=workdir, capture_output=True, text=True, timeout=180)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    for name in TRAIN:
        assert f"started {name}" in result.stdout
    assert "started server" not in result.stdout   # train runs instead of the main job
    assert "weights version" in result.stdout
    ckpt = load_checkpoint(workdir / "runs" / "train" / "policy.pt")
    assert ckpt.hparams.batch_size == 32 and ckpt.learner.updates > 0
