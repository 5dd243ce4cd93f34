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
