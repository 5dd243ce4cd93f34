"""Same seed and same commands give bit-identical trajectories, in process and over Zenoh."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from support import assert_identical, commands, trajectory

from acs_bridge.client import Client
from acs_bridge.local import LocalBackend
from acs_bridge.messages import COMMAND_SOURCES
from sim_server.config import Scenario, load_scenario
from sim_server.engine import AcsEngine

SIM = "det"
AGENT = "det"  # the same agent name on both sides, so refusal events match too


def local(scenario: Scenario, n_worlds: int = 1) -> LocalBackend:
    return LocalBackend(AcsEngine(scenario, n_worlds=n_worlds), sim=SIM, agent=AGENT)


def short_scenario(tmp_path: Path, max_steps: int) -> Path:
    path = tmp_path / "short.toml"
    path.write_text(f'name = "short"\n[uav]\ncount = 3\n[episode]\nmax_steps = {max_steps}\n')
    return path


def test_in_process_twice_is_identical() -> None:
    scenario = load_scenario("wargame", agents=4)
    sequence = commands(1, 4, 300)
    runs = [trajectory(local(scenario), 9, sequence, refuse_at=40) for _ in range(2)]
    assert_identical(*runs)
    assert any(e["kind"] == "refused_command" for e in runs[0][41].state.events)
    with pytest.raises(AssertionError, match="differs"):  # the comparison does compare
        assert_identical(runs[0], trajectory(local(scenario), 10, sequence, refuse_at=40))


def test_over_zenoh_twice_and_in_process_are_identical(start_server, endpoint) -> None:
    start_server(endpoint, "--scenario", "wargame", "--agents", "3", sim=SIM)
    sequence = commands(1, 3, 300)
    with Client(sim=SIM, connect=endpoint, agent=AGENT) as client:
        remote = [trajectory(client, 5, sequence, refuse_at=100) for _ in range(2)]
    in_process = trajectory(local(load_scenario("wargame", agents=3)), 5, sequence,
                            refuse_at=100)
    assert_identical(remote[0], remote[1])
    assert_identical(in_process, remote[0])
    moved = in_process[-1].state.uav["ecef"] - in_process[0].state.uav["ecef"]
    assert (np.linalg.norm(moved, axis=-1) > 1000.0).all()  # the trajectory is not trivial


def test_batched_worlds_with_autoresets_are_identical(start_server, endpoint,
                                                      tmp_path: Path) -> None:
    path = short_scenario(tmp_path, max_steps=12)
    start_server(endpoint, "--scenario", str(path), "--worlds", "8", sim=SIM)
    sequence = commands(8, 3, 40)
    with Client(sim=SIM, connect=endpoint, agent=AGENT) as client:
        remote = trajectory(client, 21, sequence)
    in_process = trajectory(local(load_scenario(str(path)), n_worlds=8), 21, sequence)
    assert_identical(in_process, remote)
    for tick in (13, 26, 39):  # episodes end at steps 12, 25, 38; the next step resets
        f = remote[tick]
        assert f.state.reset.all() and (f.state.episode == tick // 13).all()
        assert (f.applied_source == COMMAND_SOURCES["reset"]).all()
        assert remote[tick - 1].state.truncated.all()
        before, after = remote[tick - 1].state.target["enu"], f.state.target["enu"]
        assert not np.isclose(before, after).all(axis=(1, 2)).any()  # fresh layout per world
    targets = remote[0].state.target["enu"]
    assert len({targets[w].tobytes() for w in range(8)}) == 8  # every world its own layout


def test_different_seed_gives_different_layout() -> None:
    scenario = load_scenario("wargame", agents=3)
    backend = local(scenario, n_worlds=2)
    layouts = {}
    for seed in (1, 2, 1):
        state = backend.reset(seed).state
        layouts.setdefault(seed, []).append(
            np.concatenate([state.uav["enu"], state.radar["enu"], state.target["enu"]], axis=1))
    np.testing.assert_array_equal(layouts[1][0], layouts[1][1])
    for part in (slice(0, 3), slice(3, 7), slice(7, 10)):  # UAVs, radars, targets all move
        assert not np.isclose(layouts[1][0][:, part], layouts[2][0][:, part]).all()
