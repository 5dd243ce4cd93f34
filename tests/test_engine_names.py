"""Engine names: one name per engine (its registry key is its ``info.engine``), the
deprecated ``acs`` alias, and the in-process env on every engine."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from sim_server.engines import (
    DEFAULT_ENGINE,
    DEPRECATED_NAMES,
    ENGINES,
    UnknownEngineError,
    make_engine,
)
from sim_server.env import make_env

POLICIES = Path(__file__).resolve().parent.parent / "policies"


def test_the_built_in_engine_is_named_as_its_checkpoints_say() -> None:
    assert DEFAULT_ENGINE == "acs-like" == make_engine(DEFAULT_ENGINE, "wargame", 3, 1).info.engine
    for sidecar in POLICIES.glob("*/policy.pt.json"):
        assert json.loads(sidecar.read_text())["meta"]["engine"] in ENGINES, sidecar


def test_the_old_name_still_works_with_a_warning() -> None:
    assert DEPRECATED_NAMES == {"acs": "acs-like"}
    with pytest.warns(FutureWarning, match="'acs' is deprecated.*use 'acs-like'"):
        engine = make_engine("acs", "wargame", 3, 1)
    assert engine.info.engine == "acs-like"
    with pytest.raises(UnknownEngineError, match=r"unknown engine 'nope'; known: \["):
        make_engine("nope", "wargame", 3, 1)


def test_the_server_warns_on_the_old_name() -> None:
    # a bad scenario makes the server exit before it opens Zenoh: the name was accepted
    result = subprocess.run([sys.executable, "-m", "apps.server", "--engine", "acs",
                             "--scenario", "nope"], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert "acs-server: warning: --engine acs: engine name 'acs' is deprecated" in result.stderr
    assert "unknown scenario 'nope'" in result.stderr


@pytest.mark.parametrize(("engine", "scenario"), [("acs-like", "spread"),
                                                   ("mpe", "simple_spread")])
def test_the_in_process_env_serves_every_engine(engine: str, scenario: str) -> None:
    env = make_env(scenario, 3, engine=engine)
    assert env.backend.info.engine.engine == engine
    observations, _ = env.reset(seed=0)
    assert set(observations) == set(env.possible_agents)
    env.close()
