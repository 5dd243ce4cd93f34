"""``acs-secure init --agent ID=UAV,...``: the server of the override reserves those UAVs."""

from __future__ import annotations

import json
from pathlib import Path

import yaml

from apps import secure as cli

COMPOSE = """services:
  server:
    command: ["acs-server", "--sim", "demo", "--listen", "tcp/0.0.0.0:7447"]
  agent:
    command: ["acs-agent", "--sim", "demo", "--agent", "alpha"]
"""


def test_reserved_uavs_reach_the_servers_command_and_the_manifest(tmp_path: Path) -> None:
    compose = tmp_path / "compose.yaml"
    compose.write_text(COMPOSE)
    folder = tmp_path / "secure"
    assert cli.main(["init", str(folder), "--compose", str(compose),
                     "--agent", "alpha=uav_0,uav_1", "--agent", "bravo=uav_2"]) == 0
    override = yaml.safe_load((folder / cli.OVERRIDE).read_text())
    command = override["services"]["server"]["command"]
    assert command[command.index("--assign") + 1] == "alpha=uav_0,uav_1"
    assert "bravo=uav_2" in command
    manifest = json.loads((folder / cli.MANIFEST).read_text())
    assert manifest["agents"] == ["alpha", "bravo"]
    assert manifest["assignment"] == {"alpha": ["uav_0", "uav_1"], "bravo": ["uav_2"]}


def test_a_malformed_assignment_is_a_clear_error(tmp_path: Path, capsys) -> None:
    assert cli.main(["init", str(tmp_path / "s"), "--no-compose", "--agent", "alpha="]) == 2
    assert "AGENT=UAV" in capsys.readouterr().err


ANCHORED = """x-service: &service
  image: acs-gateway:local
  profiles: [main]
services:
  server:
    <<: *service
    command: ["acs-server", "--sim", "demo", "--listen", "tcp/0.0.0.0:7447"]
  agent:
    <<: *service
    command: ["acs-agent", "--shipped", "--sim", "demo"]
    environment: {ACS_ZENOH_CONNECT: "tcp/server:7447"}
    depends_on: {server: {condition: service_healthy}}
"""


def test_the_override_flies_every_named_agent_and_none_that_owns_nothing(
        tmp_path: Path) -> None:
    compose = tmp_path / "compose.yaml"
    compose.write_text(ANCHORED)
    folder = tmp_path / "secure"
    assert cli.main(["init", str(folder), "--compose", str(compose),
                     "--agent", "alpha=uav_0,uav_1", "--agent", "bravo=uav_2"]) == 0
    services = yaml.safe_load((folder / cli.OVERRIDE).read_text())["services"]
    assert sorted(services) == ["agent", "agent-bravo", "server"]
    alpha, bravo = services["agent"], services["agent-bravo"]
    assert alpha["command"] == ["acs-agent", "--shipped", "--sim", "demo", "--agent", "alpha"]
    assert bravo["command"] == ["acs-agent", "--shipped", "--sim", "demo", "--agent", "bravo"]
    assert alpha["environment"]["ZENOH_CONFIG"].endswith("agent-alpha/zenoh.json5")
    assert bravo["environment"] == {"ACS_ZENOH_CONNECT": "tls/server:7447",
                                    "ZENOH_CONFIG": str(folder / "agent-bravo/zenoh.json5")}
    # a new service is whole: compose does not merge it with anything
    assert bravo["image"] == "acs-gateway:local" and bravo["profiles"] == ["main"]
    assert bravo["depends_on"] == {"server": {"condition": "service_healthy"}}
    assert [v for v in bravo["volumes"] if "agent-" in v] == [
        f"{folder / 'agent-bravo'}:{folder / 'agent-bravo'}:ro"]


def test_retiring_an_agent_removes_its_identity_and_its_uavs(tmp_path: Path, capsys) -> None:
    folder = tmp_path / "secure"
    compose = tmp_path / "compose.yaml"
    compose.write_text(ANCHORED)
    assert cli.main(["init", str(folder), "--compose", str(compose),
                     "--agent", "alpha=uav_0,uav_1", "--agent", "bravo=uav_2"]) == 0
    assert cli.main(["rotate", str(folder), "--retire", "bravo"]) == 0
    manifest = json.loads((folder / cli.MANIFEST).read_text())
    assert "bravo" not in manifest["agents"] and manifest["assignment"] == {
        "alpha": ["uav_0", "uav_1"]}
    assert not (folder / "agent-bravo").exists()
    services = yaml.safe_load((folder / cli.OVERRIDE).read_text())["services"]
    assert "bravo=uav_2" not in services["server"]["command"]
    assert "agent-bravo" not in services
    assert cli.main(["rotate", str(folder), "--retire", "charlie"]) == 2
    assert "not an agent of this deployment" in capsys.readouterr().err


def test_an_assignment_to_an_agent_without_an_identity_is_refused(tmp_path: Path,
                                                                  capsys) -> None:
    folder = tmp_path / "secure"
    assert cli.main(["init", str(folder), "--no-compose", "--agent", "alpha=uav_0",
                     "--agent", "bravo=uav_2"]) == 0
    manifest = json.loads((folder / cli.MANIFEST).read_text())
    manifest["agents"].remove("bravo")              # retired by hand, assignment left
    (folder / cli.MANIFEST).write_text(json.dumps(manifest))
    assert cli.main(["rotate", str(folder)]) == 2
    err = capsys.readouterr().err
    assert "reserves UAVs for bravo" in err and "--retire" in err
