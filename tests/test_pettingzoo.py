"""The PettingZoo env and the in-process backend, in process and over a real server."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from acs_bridge.client import GatewayError
from acs_bridge.local import LocalBackend
from acs_bridge.messages import COMMAND_SOURCES
from acs_bridge.pettingzoo_env import AcsParallelEnv, keep_going
from sim_server.config import parse_scenario
from sim_server.engine import AcsEngine
from sim_server.env import make_env


def api_test(env: AcsParallelEnv) -> None:
    """``parallel_api_test`` with its warnings (dead agents given data...) made errors."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(env, num_cycles=1000)


def backend(n_worlds: int = 1, max_steps: int = 1000) -> LocalBackend:
    scenario = parse_scenario({"name": "short", "episode": {"max_steps": max_steps}})
    return LocalBackend(AcsEngine(scenario, n_worlds=n_worlds))


@pytest.mark.parametrize("scenario", ["wargame", "spread"])
@pytest.mark.parametrize("agents", [3, 4])
def test_parallel_api_in_process(scenario: str, agents: int) -> None:
    env = make_env(scenario, agents)
    assert env.possible_agents == [f"uav_{i}" for i in range(agents)]
    api_test(env)
    assert env.agents == []  # the last episode ran to its end
    env.close()


def test_parallel_api_over_zenoh(start_server, endpoint) -> None:
    start_server(endpoint, "--scenario", "wargame", "--agents", "3", sim="pz")
    env = make_env("wargame", 3, remote={"sim": "pz", "connect": endpoint})
    api_test(env)
    env.close()


def test_env_over_zenoh_equals_env_in_process(start_server, endpoint) -> None:
    start_server(endpoint, "--scenario", "spread", "--agents", "4", sim="pz2")
    with pytest.raises(ValueError, match="serves scenario 'spread'"):
        make_env("wargame", 4, remote={"sim": "pz2", "connect": endpoint})
    with pytest.raises(ValueError, match="4 agents, not 3"):
        make_env("spread", 3, remote={"sim": "pz2", "connect": endpoint})
    envs = [make_env("spread", 4), make_env("spread", 4, remote={"sim": "pz2",
                                                                 "connect": endpoint})]
    runs = []
    for env in envs:
        for agent in env.possible_agents:
            env.action_space(agent).seed(11)
        obs, infos = env.reset(seed=5)
        run = [(obs, infos)]
        for _ in range(150):
            actions = {a: env.action_space(a).sample() for a in env.agents}
            obs, rewards, _, _, infos = env.step(actions)
            run.append((obs, rewards, infos))
        runs.append(run)
        env.close()
    for local, remote in zip(*runs, strict=True):
        for a, b in zip(local, remote, strict=True):
            for agent in a:
                left, right = a[agent], b[agent]
                if isinstance(left, dict):  # infos: compare the positions bit for bit
                    assert [left[k] for k in ("lat", "lon", "alt")] == \
                        [right[k] for k in ("lat", "lon", "alt")]
                    assert left["ecef"].tobytes() == right["ecef"].tobytes()
                    assert left["events"] == right["events"]
                else:
                    assert np.asarray(left).tobytes() == np.asarray(right).tobytes()


def test_actions_map_to_commands_and_missing_agents_hold() -> None:
    env = AcsParallelEnv(backend())
    env.reset(seed=1)
    start = env.frame
    _, heading = keep_going(start, env.v_min, env.v_max)
    env.step({"uav_0": np.array([100.0, 0.5, 0.0, 0.0]),  # too fast: clipped to v_max
              "uav_1": np.array([0.0, 0.0, 0.0, 1.0])})    # too slow, flat: keeps heading
    f = env.frame
    np.testing.assert_array_equal(f.applied_velocity[0], [35.0, 12.0, 20.0])
    np.testing.assert_allclose(f.applied_direction[0, 0], [1.0, 0.0, 0.0])
    np.testing.assert_allclose(f.applied_direction[0, 1], heading[0, 1], atol=1e-6)
    np.testing.assert_allclose(f.applied_direction[0, 2], heading[0, 2], atol=1e-6)
    assert (f.applied_source == COMMAND_SOURCES["command"]).all()
    first = f
    env.step({"uav_2": np.array([30.0, -3.0, 0.0, 0.0])})  # the others repeat their command
    np.testing.assert_array_equal(env.frame.applied_velocity[0], [35.0, 12.0, 30.0])
    np.testing.assert_array_equal(env.frame.applied_direction[0, :2],
                                  first.applied_direction[0, :2])
    np.testing.assert_allclose(env.frame.applied_direction[0, 2], [-1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="shape"):
        env.step({"uav_0": np.zeros(3)})
    with pytest.raises(ValueError, match="not live"):
        env.step({"uav_9": np.zeros(4)})


def test_non_finite_action_is_refused_and_world_unchanged() -> None:
    env = AcsParallelEnv(backend())
    env.reset(seed=2)
    before = env.frame
    with pytest.raises(GatewayError) as refused:
        env.step({"uav_0": np.array([np.nan, 1.0, 0.0, 0.0])})
    assert refused.value.code == "bad_value"
    assert env.frame is before and env.frame.tick == 0
    infos = env.step({})[4]  # every UAV holds: the refusal became nobody's last command
    assert env.frame.tick == 1
    assert (env.frame.applied_velocity == 20.0).all()
    refusals = [e for e in infos["uav_0"]["events"] if e["kind"] == "refused_command"]
    assert [(e["code"], e["tick"]) for e in refusals] == [("bad_value", 0)]
    later = env.step({})[4]["uav_0"]["events"]
    assert all(e["kind"] != "refused_command" for e in later)  # reported once


def test_batched_server_env_plays_one_world_and_holds_the_others() -> None:
    env = AcsParallelEnv(backend(n_worlds=3, max_steps=5), world=1, render_mode="ansi")
    obs, infos = env.reset(seed=3)
    assert "tick 0 world 1" in env.render()
    np.testing.assert_array_equal(obs["uav_0"], env.frame.state.obs[1, 0])
    for step in range(1, 6):
        previous = env.frame
        hold_v, hold_d = keep_going(previous, env.v_min, env.v_max)
        actions = {a: np.array([25.0, 0.0, 1.0, 0.0]) for a in env.agents}
        obs, rewards, terminations, truncations, infos = env.step(actions)
        f = env.frame
        assert (f.applied_velocity[1] == 25.0).all()
        np.testing.assert_allclose(f.applied_direction[1], np.tile([0.0, 1.0, 0.0], (3, 1)))
        for w in (0, 2):
            np.testing.assert_allclose(f.applied_velocity[w], hold_v[w], rtol=1e-6)
            np.testing.assert_allclose(f.applied_direction[w], hold_d[w], atol=1e-6)
        assert all(e["world"] in (1, -1) for e in infos["uav_0"]["events"])
        assert infos["uav_2"]["lat"] == f.state.uav["lla"][1, 2, 0]
        np.testing.assert_array_equal(infos["uav_2"]["ecef"], f.state.uav["ecef"][1, 2])
        assert rewards["uav_1"] == f.state.reward[1, 1]
        assert set(truncations.values()) == {step == 5}
        assert not any(terminations.values())
    assert env.agents == []
    ends = [e for e in infos["uav_0"]["events"] if e["kind"] == "episode_end"]
    assert [(e["world"], e["reason"]) for e in ends] == [(1, "truncated")]
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})


def test_seeded_resets_are_reproducible() -> None:
    env = make_env("wargame", 3)
    first, _ = env.reset(seed=7)
    following = [env.reset()[0] for _ in range(2)]
    again, _ = env.reset(seed=7)
    following_again = [env.reset()[0] for _ in range(2)]
    same = [np.array_equal(a["uav_0"], b["uav_0"])
            for a, b in zip([first, *following], [again, *following_again], strict=True)]
    assert same == [True, True, True]
    assert not np.array_equal(first["uav_0"], following[0]["uav_0"])
    assert env.state().shape == env.state_space.shape


def test_local_backend_refuses_like_the_server_and_keeps_the_world() -> None:
    with backend() as refused, backend() as clean:
        assert refused.info.mode == "lockstep" and refused.info.engine.n_agents == 3
        with pytest.raises(RuntimeError, match="reset"):
            refused.step(np.full((1, 3), 20.0), np.ones((1, 3, 3)))
        with pytest.raises(GatewayError) as bad_seed:
            refused.reset(-1)
        assert bad_seed.value.code == "bad_value"
        refused.reset(4)
        clean.reset(4)
        velocity, direction = np.full((1, 3), 20.0), np.tile([1.0, 1.0, 0.0], (1, 3, 1))
        bad = [((np.full((1, 2), 20.0), direction), "bad_shape"),
               ((np.full((1, 3), 99.0), direction), "bad_value"),
               ((velocity, np.zeros((1, 3, 3))), "bad_value"),
               ((velocity[:, :1], direction[:, :1], ["uav_7"]), "unknown_uav"),
               ((velocity[:, :1].repeat(2, 1), direction[:, :2], ["uav_0", "uav_0"]),
                "malformed")]
        for args, code in bad:
            with pytest.raises(GatewayError) as exc:
                refused.step(*args)
            assert exc.value.code == code
            assert refused.latest.tick == 0
        a, b = refused.step(velocity, direction), clean.step(velocity, direction)
        assert a.state.uav["enu"].tobytes() == b.state.uav["enu"].tobytes()
        assert a.state.obs.tobytes() == b.state.obs.tobytes()
        reported = [e["code"] for e in a.state.events if e["kind"] == "refused_command"]
        assert reported == [code for _, code in bad]
        partial = refused.step(velocity[:, :1] + 5.0, direction[:, :1], uavs=["uav_1"])
        np.testing.assert_array_equal(partial.applied_source[0],
                                      [COMMAND_SOURCES[s] for s in ("held", "command", "held")])
