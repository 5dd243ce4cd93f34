"""A new kind of task is one module plus a TOML file: the test suite's family ``beacon``
(``tests/families/beacon.py``, ``tests/scenarios/beacon.toml``) runs on the default, compiled,
kernel with nothing else edited, bit for bit as on numpy; and every family's compiled functions
give, run as plain Python, the same bits (so what numba compiles is what the module says).
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_compiled_engine import run_both

from agents.pilots.obs_view import ObservationView
from sim_server.config import Scenario, load_scenario, parse_scenario
from sim_server.engine import AcsEngine
from sim_server.families import FAMILIES
from tests.test_engine import east, place

ROOT = Path(__file__).resolve().parents[1]
BEACON_TOML = ROOT / "tests" / "scenarios" / "beacon.toml"
BEACON = "tests.families.beacon"
"""The family's dotted name, as the TOML file gives it."""


def test_the_family_is_its_module_and_toml_alone() -> None:
    """Nothing in the engine names it: no registry row, no kernel code, no family code."""
    assert BEACON not in FAMILIES.values() and "beacon" not in FAMILIES
    for path in (ROOT / "sim_server").rglob("*"):
        if path.suffix in {".py", ".toml", ".md"}:
            assert "beacon" not in path.read_text(), f"{path} names the test family"
    scenario = load_scenario(str(BEACON_TOML))
    assert scenario.family.name == BEACON
    assert scenario.family.options.beacon_scale_m == 800.0


def test_it_runs_on_the_default_compiled_kernel_as_on_numpy() -> None:
    scenario = load_scenario(str(BEACON_TOML), agents=4)
    engine = AcsEngine(scenario, 2)
    assert engine.kernel == "numba" and engine._compiled is not None
    assert [f.name for f in engine.info.observation] == ["self_vel", "beacon_rel",
                                                         "found_share"]
    kinds = run_both(scenario, 8, 5, steps=250)
    assert {"arrival", "collision", "episode_end"} <= kinds.keys(), kinds


@pytest.mark.parametrize("kernel", ["numba", "numpy"])
def test_its_observation_and_reward_are_its_card(kernel: str) -> None:
    scenario = parse_scenario({"name": "b", "uav": {"count": 2}, "radar": {"count": 1},
                               "family": {"name": BEACON, "beacon_scale_m": 250.0}})
    engine = AcsEngine(scenario, 1, kernel=kernel)
    engine.reset(seed=0)
    place(engine, uavs=[[0, 0], [3000, 3000]], targets=[[2000, 100], [-3000, 4000]],
          radars=[[-4000, -4000]])
    result = engine.step(*east(engine, 12.0))   # both fly 12 m east
    view = ObservationView(engine.info)
    own = np.array([[12.0, 0.0], [3012.0, 3000.0]])
    nearest = np.array([[2000.0, 100.0], [2000.0, 100.0]])
    rel = view.get(result.obs, "beacon_rel")[0]
    assert rel.tobytes() == ((nearest - own) / 1000.0).astype(np.float32).tobytes()
    assert view.get(result.obs, "found_share")[0].tolist() == [[0.0], [0.0]]
    distance = np.hypot(*(nearest - own).T)
    assert result.reward[0].tobytes() == (-distance / 250.0).astype(np.float32).tobytes()


def digest(scenario: Scenario, kernel: str) -> str:
    """SHA-256 of every observation, reward and flag of a short seeded run with resets."""
    engine = AcsEngine(scenario, 2, kernel=kernel)
    h = hashlib.sha256(engine.reset(3).obs.tobytes())
    rng = np.random.default_rng(3)
    n = scenario.uav.count
    for _ in range(30):
        step = engine.step(rng.uniform(12.0, 35.0, (2, n)), rng.normal(size=(2, n, 3)))
        for part in (step.obs, step.reward, step.terminated, step.truncated, step.reset):
            h.update(part.tobytes())
    return h.hexdigest()


def small(family: str) -> Scenario:
    """A small eventful scenario of ``family``, every optional reward term on."""
    options = {"radar_sensing_range_m": 2500.0} if family == "wargame_po" else {}
    table = {"name": "small", "uav": {"count": 3, "collision_range_m": 300.0},
             "radar": {"count": 2}, "episode": {"max_steps": 12},
             "reward": {"progress_weight": 3.0, "boundary_penalty": 1.0,
                        "proximity_penalty": 2.0}, "family": {"name": family, **options}}
    if family == BEACON:
        return load_scenario(str(BEACON_TOML))
    return parse_scenario(table)


PLAIN = """
import sys
sys.path[:0] = ["tests", "."]
from test_family_module import digest, small
for family in sys.argv[1:]:
    print(digest(small(family), "numba"), digest(small(family), "numpy"))
"""
"""Prints the digests of each family named, run with numba's compiler off."""


def test_plain_python_gives_the_compiled_bits() -> None:
    """With ``NUMBA_DISABLE_JIT`` every kernel, the families' functions included, runs as the
    Python it is written in (index errors raise there): the same bits as compiled."""
    families = [*FAMILIES, BEACON]
    compiled = [f"{digest(small(f), 'numba')} {digest(small(f), 'numpy')}" for f in families]
    for line, family in zip(compiled, families, strict=True):
        numba_run, numpy_run = line.split()
        assert numba_run == numpy_run, family
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    plain = subprocess.run([sys.executable, "-c", PLAIN, *families], cwd=ROOT, env=env,
                           capture_output=True, text=True, timeout=240, check=True)
    assert plain.stdout.split("\n")[:len(families)] == compiled
