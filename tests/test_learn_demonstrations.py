"""Options for avoiding radars: decision interval, planner demonstrations, behaviour cloning."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from test_experience import INFO, N, _frame

from acs_bridge.local import LocalBackend
from agents.learn.checkpoint import read_settings
from agents.learn.experience import ExperienceBuilder
from agents.learn.flight import FlightOptions
from agents.learn.hparams import OPTIONAL_FIELDS, Hyperparameters
from agents.learn.macro import MacroSteps
from agents.learn.networks import Critic
from agents.learn.overrides import parse_sets, resolve
from agents.learn.registry import make_learner
from agents.learn.replay import ReplayBuffer, Steps
from agents.learn.updates import CloningTerm, cloning_loss
from agents.pilots.decisions import HeldCommands
from agents.pilots.demonstrations import DemonstrationMix
from agents.pilots.learned import LearnedPolicy
from sim_server.config import load_scenario
from sim_server.engine import AcsEngine


def test_new_options_default_off_and_are_left_out_of_the_dict_until_set() -> None:
    hp = Hyperparameters()
    assert (hp.demo_worlds, hp.bc_weight, hp.bc_q_filter) == (0, 0.0, False)
    assert not set(OPTIONAL_FIELDS) & set(hp.to_dict())
    hp = Hyperparameters.from_dict({"demo_worlds": 2, "bc_weight": 2, "bc_q_filter": True})
    assert {k: v for k, v in hp.to_dict().items() if k in OPTIONAL_FIELDS} == {
        "demo_worlds": 2, "bc_weight": 2.0, "bc_q_filter": True}
    assert Hyperparameters.from_dict(hp.to_dict()) == hp
    flight = FlightOptions.from_dict({"action_repeat": 4, "shield_margin_m": 250,
                                      "shield_lookahead_m": 450, "homing_m": 1000})
    assert flight.to_dict() == {"action_repeat": 4, "shield_margin_m": 250.0,
                                "shield_version": 1, "shield_lookahead_m": 450.0,
                                "homing_m": 1000.0}
    assert FlightOptions.from_dict(flight.to_dict()) == flight
    assert FlightOptions().to_dict() == {}


def test_flight_options_saved_among_hyperparameters_are_split_out() -> None:
    legacy = {"algo": "maddpg", "hidden": 8, "action_repeat": 4, "shield_margin_m": 250.0,
              "homing_m": 1000.0}
    hp, flight = read_settings({"hparams": legacy})
    assert hp == Hyperparameters(hidden=8)
    assert flight == FlightOptions(action_repeat=4, shield_margin_m=250.0, shield_version=1,
                                   homing_m=1000.0)
    hp, flight = read_settings({"hparams": {"hidden": 8}, "flight": {"homing_m": 500}})
    assert flight.homing_m == 500.0 and not flight.shielded


@pytest.mark.parametrize("values", [{"demo_worlds": -1}, {"bc_weight": 1.0},
                                    {"bc_q_filter": True, "demo_worlds": 0},
                                    {"bc_q_filter": 1}, {"demo_worlds": True},
                                    {"action_repeat": 2}, {"homing_m": 1.0}])
def test_bad_option_values_are_refused(values: dict) -> None:
    with pytest.raises(ValueError):
        Hyperparameters.from_dict(values)


@pytest.mark.parametrize("values", [{"action_repeat": 0}, {"action_repeat": True},
                                    {"homing_m": -1.0}, {"homing_m": float("nan")},
                                    {"homing_m": float("inf")}, {"shield_margin_m": "250"},
                                    {"wings": 2}])
def test_bad_flight_options_are_refused(values: dict) -> None:
    with pytest.raises(ValueError):
        FlightOptions.from_dict(values)


def test_mardpg_refuses_what_it_does_not_implement() -> None:
    with pytest.raises(ValueError, match="mardpg does not support"):
        make_learner(Hyperparameters.from_dict({"algo": "mardpg", "demo_worlds": 1,
                                                "bc_weight": 1.0}), 2, 3)
    with pytest.raises(ValueError, match="mardpg does not support action_repeat"):
        resolve("mardpg", {"action_repeat": 2})


def _steps(worlds: list[int], reward: float, done: bool = False) -> Steps:
    m = len(worlds)
    return Steps(worlds=np.array(worlds), obs=np.full((m, 1, 1), reward, np.float32),
                 state=np.zeros((m, 1, 0), np.float32),
                 actions=np.full((m, 1, 3), reward, np.float32),
                 rewards=np.full((m, 1), reward, np.float32),
                 next_obs=np.full((m, 1, 1), reward + 1, np.float32),
                 next_state=np.zeros((m, 1, 0), np.float32),
                 terminated=np.full(m, float(done), np.float32), truncated=np.zeros(m, np.float32),
                 demo=np.ones(m, np.float32))


def test_macro_steps_sum_rewards_per_decision_and_drop_partial_ones() -> None:
    macro = MacroSteps(n_worlds=2, every=3)
    # world 0 decides at step 0; world 1 joins at step 1, mid-decision: dropped.
    assert len(macro.add(_steps([0, 1], 1.0), np.array([0, 1]), np.array([1, 2])).worlds) == 0
    assert len(macro.add(_steps([0, 1], 2.0), np.array([1, 2]), np.array([2, 3])).worlds) == 0
    out = macro.add(_steps([0, 1], 4.0), np.array([2, 3]), np.array([3, 4]))
    assert out.worlds.tolist() == [0]
    assert out.rewards[0, 0] == 7.0 and out.obs[0, 0, 0] == 1.0 and out.actions[0, 0, 0] == 1.0
    assert out.next_obs[0, 0, 0] == 5.0 and out.demo.tolist() == [1.0]
    out = macro.add(_steps([0, 1], 8.0, done=True), np.array([3, 4]), np.array([4, 5]))
    assert out.worlds.tolist() == [0, 1]                    # world 1 opened at step 3
    assert out.rewards[:, 0].tolist() == [8.0, 12.0] and out.terminated.tolist() == [1.0, 1.0]
    macro.drop()
    assert not macro.open.any()


def test_builder_flags_demonstration_worlds_and_folds_decisions() -> None:
    hp = Hyperparameters(buffer_size=64, hidden=8, demo_worlds=1, bc_weight=1.0)
    builder = ExperienceBuilder(make_learner(hp, N, 3), INFO, action_repeat=2)
    builder.add(_frame(0, (True, True), applied=False))
    assert builder.add(_frame(1, (False, False))) == 0      # decisions of 2 ticks still open
    assert builder.add(_frame(2, (False, False))) == 2
    replay = builder.replay
    assert replay.demo[:2].tolist() == [1.0, 0.0]
    assert replay.rewards[0, 0] == 1.0 + 2.0                # the two ticks' rewards, summed
    np.testing.assert_array_equal(replay.obs[0], _frame(0, (True, True)).state.obs[0])
    np.testing.assert_array_equal(replay.next_obs[1], _frame(2, (False, False)).state.obs[1])


def test_replay_buffer_keeps_and_samples_the_demo_flags() -> None:
    replay = ReplayBuffer(8, 1, 1)
    replay.add_steps(_steps([0, 1], 1.0))
    replay.add(np.zeros((1, 1, 1)), np.zeros((1, 1, 3)), np.zeros((1, 1)), np.zeros((1, 1, 1)),
               np.zeros(1), np.zeros(1))
    assert replay.demo[:3].tolist() == [1.0, 1.0, 0.0]
    assert replay.sample(4, np.random.default_rng(0)).demo.shape == (4,)


def test_cloning_loss_counts_demonstrations_and_the_q_filter_drops_worse_ones() -> None:
    torch.manual_seed(0)
    critic = Critic(1, 2, 3, 8)
    obs, actions = torch.zeros(4, 1, 2), torch.zeros(4, 1, 3)
    policy = torch.ones(4, 3)
    demo = torch.tensor([1.0, 1.0, 0.0, 0.0])
    loss = cloning_loss(critic, obs, actions, 0, policy, CloningTerm(demo, 2.0))
    assert loss.item() == pytest.approx(2.0 * 3.0)          # |1 - 0|^2 * 3 components
    filtered = cloning_loss(critic, obs, actions, 0, policy, CloningTerm(demo, 2.0, True))
    better = (critic(obs, actions) > critic(obs, torch.ones(4, 1, 3))).float()
    assert filtered.item() == pytest.approx(6.0 * float((better * demo).sum()) / 2.0)


def test_behaviour_cloning_pulls_the_actors_to_the_demonstrated_actions() -> None:
    def distance(bc_weight: float) -> float:
        hp = Hyperparameters(hidden=16, batch_size=32, demo_worlds=1, bc_weight=bc_weight,
                             lr_actor=0.01, seed=3) if bc_weight else \
            Hyperparameters(hidden=16, batch_size=32, lr_actor=0.01, seed=3)
        learner = make_learner(hp, 1, 2)
        replay = ReplayBuffer(64, 1, 2)
        rng = np.random.default_rng(0)
        demo_action = np.array([1.0, 0.0, 1.0], np.float32)
        obs = rng.normal(size=(64, 1, 2)).astype(np.float32)
        replay.add(obs, np.tile(demo_action, (64, 1, 1)), np.zeros((64, 1)), obs,
                   np.zeros(64), np.zeros(64), np.ones(64))
        for _ in range(40):
            learner.update(replay.sample(32, rng))
        acted, _ = learner.act(obs, learner.initial_state(64))
        acted[..., 1:] /= np.linalg.norm(acted[..., 1:], axis=-1, keepdims=True)
        return float(np.abs(acted - demo_action).mean())

    assert distance(5.0) < 0.5 * distance(0.0)


class _Constant:
    """A frame policy answering every world with speed = the tick."""

    def act_frame(self, frame):
        k = frame.state.obs.shape[0]
        return np.full((k, N), float(frame.tick)), np.zeros((k, N, 3))


def test_held_commands_change_only_at_decision_steps() -> None:
    held = HeldCommands(_Constant(), every=2)
    speeds = [held.act_frame(_frame(t, (t == 0, t == 0)))[0][0, 0] for t in range(5)]
    assert speeds == [0.0, 0.0, 2.0, 2.0, 4.0]
    frame = _frame(3, (False, True))                        # world 1 reset: it decides
    speed = held.act_frame(frame)[0]
    assert speed[0, 0] == 4.0 and speed[1, 0] == 3.0
    held.forget()
    assert held.held is None
    with pytest.raises(ValueError):
        HeldCommands(_Constant(), every=0)


def test_demonstration_mix_flies_the_planner_on_the_first_worlds_only() -> None:
    scenario = load_scenario("wargame", agents=3)
    with LocalBackend(AcsEngine(scenario, n_worlds=3)) as backend:
        info = backend.info.engine
        frame = backend.reset(seed=4)
        learner = make_learner(Hyperparameters(hidden=8, demo_worlds=1, bc_weight=1.0),
                               info.n_agents, info.obs_size)
        learned = LearnedPolicy(learner, info)
        mix = DemonstrationMix(learned, info, demo_worlds=1)
        speed, direction = mix.act_frame(frame)
        plan_speed, plan_direction = mix.planner.act_frame(frame)
        own_speed, own_direction = learned.act_frame(frame)
    np.testing.assert_allclose(direction[0], plan_direction[0], atol=1e-6)
    np.testing.assert_allclose(speed[0], plan_speed[0], atol=1e-5)
    np.testing.assert_allclose(speed[1:], own_speed[1:], atol=1e-6)
    np.testing.assert_allclose(direction[1:], own_direction[1:], atol=1e-6)


def test_acs_train_hands_every_option_to_the_trainer_unchanged(tmp_path) -> None:
    from apps import train as train_app
    from apps.trainer import build_parser as trainer_parser
    from launch.stack import Stack

    args = train_app.build_parser().parse_args(
        ["--algo", "maddpg", "--set", "demo_worlds=2", "--set", "bc_weight=0.5",
         "--set", "bc_q_filter=true", "--set", "action_repeat=3", "--set", "homing_m=800"])
    settings = train_app.resolve_settings(args)
    assert settings.flight == FlightOptions(action_repeat=3, homing_m=800.0)
    stack = Stack("train", endpoint="tcp/127.0.0.1:1")
    command = train_app.child_commands(args, stack, tmp_path, settings)["trainer"]
    trainer = trainer_parser().parse_args(command[command.index("--sim"):])
    assert resolve("maddpg", parse_sets(trainer.set)) == settings


def test_the_agent_flies_the_options_it_was_trained_with() -> None:
    from apps.agent import with_options

    scenario = load_scenario("wargame", agents=3)
    with LocalBackend(AcsEngine(scenario, n_worlds=2)) as backend:
        info = backend.info.engine

    def policy(flight: FlightOptions | None = None, **options: object) -> LearnedPolicy:
        hp = Hyperparameters.from_dict({"hidden": 8, **options})
        return LearnedPolicy(make_learner(hp, info.n_agents, info.obs_size), info,
                             flight=flight)

    plain = policy()
    assert with_options(plain, info, train=True) is plain
    held = with_options(policy(FlightOptions(action_repeat=3), demo_worlds=1, bc_weight=1.0),
                        info, train=True)
    assert isinstance(held, HeldCommands) and held.every == 3
    assert isinstance(held.policy, DemonstrationMix)
    evaluated = with_options(policy(demo_worlds=1), info, train=False)
    assert isinstance(evaluated, LearnedPolicy)             # evaluation never flies the planner
