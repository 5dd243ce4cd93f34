"""Update rules on fixed batches, the learners, the action map and the hyperparameters."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from agents.learn.action_map import DIRECTION_EPS, canonical, from_command, to_command
from agents.learn.hparams import Hyperparameters
from agents.learn.maddpg import MADDPG
from agents.learn.mardpg import MARDPG
from agents.learn.networks import Actor, Critic, RecurrentActor
from agents.learn.registry import make_learner
from agents.learn.replay import SequenceBatch, TransitionBatch
from agents.learn.updates import actor_update, critic_update, soft_update, td_target

N, D, B = 3, 6, 64


def _transitions(rng: np.random.Generator, b: int = B) -> TransitionBatch:
    obs = rng.normal(size=(b, N, D)).astype(np.float32)
    actions = from_command(rng.uniform(10, 50, (b, N)), rng.normal(size=(b, N, 3)), 10, 50)
    return TransitionBatch(obs=obs, actions=actions,
                           rewards=obs[:, :, 0] - obs[:, :, 1] * actions[:, :, 1],
                           next_obs=rng.normal(size=(b, N, D)).astype(np.float32),
                           terminated=(rng.random(b) < 0.1).astype(np.float32),
                           truncated=np.zeros(b, np.float32))


def _sequences(rng: np.random.Generator, b: int = 16, w: int = 5, h: int = 8) -> SequenceBatch:
    t = _transitions(rng, b * w)
    valid = np.arange(w)[None, :] < rng.integers(1, w + 1, size=b)[:, None]
    burn = np.minimum(rng.integers(0, 3, size=b), valid.sum(1) - 1)

    def shaped(x: np.ndarray) -> np.ndarray:
        x = x.reshape(b, w, *x.shape[1:])
        return np.where(valid.reshape(b, w, *([1] * (x.ndim - 2))), x, 0).astype(np.float32)

    return SequenceBatch(
        obs=shaped(t.obs), actions=shaped(t.actions), rewards=shaped(t.rewards),
        next_obs=shaped(t.next_obs), terminated=shaped(t.terminated),
        truncated=shaped(t.truncated),
        hidden=rng.normal(0, 0.3, (b, N, 2, h)).astype(np.float32),
        next_hidden=rng.normal(0, 0.3, (b, N, 2, h)).astype(np.float32),
        valid=valid, loss_mask=(valid & (np.arange(w) >= burn[:, None])).astype(np.float32),
        burn_in=burn, episode=np.where(valid, np.arange(b)[:, None], -1))


# ---- action map -------------------------------------------------------------------------

def test_action_map_ranges_and_round_trip() -> None:
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.5, 1.5, size=(5, 4, 3)).astype(np.float32)
    velocity, direction = to_command(actions, 12.0, 40.0)
    assert velocity.shape == (5, 4) and direction.shape == (5, 4, 3)
    assert velocity.min() >= 12.0 and velocity.max() <= 40.0
    np.testing.assert_allclose(np.linalg.norm(direction, axis=-1), 1.0, atol=1e-6)
    assert (direction[..., 2] == 0).all()
    back = from_command(velocity, direction, 12.0, 40.0)
    expected = canonical(torch.as_tensor(np.clip(actions, -1, 1))).numpy()
    np.testing.assert_allclose(back, expected, atol=1e-5)
    np.testing.assert_allclose(to_command(back, 12.0, 40.0)[0], velocity, atol=1e-4)
    np.testing.assert_allclose(to_command(back, 12.0, 40.0)[1], direction, atol=1e-6)


def test_action_map_endpoints_and_degenerate_direction() -> None:
    v, d = to_command(np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, -0.5], [0.0, 0.3, 0.4]]), 10, 30)
    np.testing.assert_allclose(v, [10.0, 30.0, 20.0])
    np.testing.assert_allclose(d, [[1, 0, 0], [0, -1, 0], [0.6, 0.8, 0]], atol=1e-6)
    a = from_command(np.array([5.0, 99.0]), np.array([[0, 0, 1.0], [0, 2.0, 7.0]]), 10, 30)
    np.testing.assert_allclose(a, [[-1, 1, 0], [1, 0, 1]], atol=1e-6)   # up part ignored
    tiny = canonical(torch.tensor([[0.2, DIRECTION_EPS / 2, 0.0]]))
    np.testing.assert_allclose(tiny.numpy(), [[0.2, 1.0, 0.0]])
    with pytest.raises(ValueError, match="v_min"):
        to_command(np.zeros((1, 3)), 30, 10)


# ---- hyperparameters --------------------------------------------------------------------

def test_hparams_defaults_from_dict_and_unknown_keys() -> None:
    hp = Hyperparameters()
    assert (hp.hidden, hp.lr_actor, hp.lr_critic, hp.gamma, hp.batch_size) == (
        64, 0.01, 0.01, 0.95, 1024)
    assert Hyperparameters.from_dict(hp.to_dict()) == hp
    assert Hyperparameters.from_dict({"algo": "mardpg", "gamma": 1}).gamma == 1.0
    with pytest.raises(ValueError, match=r"unknown hyperparameter\(s\) \['gama'\]"):
        Hyperparameters.from_dict({"gama": 0.9})
    with pytest.raises(ValueError, match="batch_size"):
        Hyperparameters.from_dict({"batch_size": "big"})
    with pytest.raises(ValueError, match="algo"):
        Hyperparameters(algo="dqn")
    with pytest.raises(ValueError, match="tau"):
        Hyperparameters(tau=0)
    assert make_learner(Hyperparameters(hidden=8), N, D).samples_per_update == 1024
    recurrent = Hyperparameters(algo="mardpg", hidden=8, lstm_hidden=4, seq_len=8)
    assert make_learner(recurrent, N, D).samples_per_update == 128
    assert hp.exploration_std(0) == hp.noise_std
    assert hp.exploration_std(10 * hp.noise_decay_steps) == hp.noise_std_final


# ---- update rules on fixed batches ------------------------------------------------------

def test_td_target_bootstraps_unless_terminated() -> None:
    y = td_target(torch.tensor([1.0, 1.0]), torch.tensor([0.0, 1.0]), torch.tensor([10.0, 10.0]),
                  0.9)
    np.testing.assert_allclose(y.numpy(), [10.0, 1.0])


def test_soft_update_math() -> None:
    torch.manual_seed(0)
    target, source = Actor(4, hidden=8), Actor(4, hidden=8)
    before = [p.clone() for p in target.parameters()]
    soft_update(target, source, 0.25)
    for t, t0, s in zip(target.parameters(), before, source.parameters(), strict=True):
        torch.testing.assert_close(t, 0.25 * s + 0.75 * t0)
    soft_update(target, source, 1.0)
    for t, s in zip(target.parameters(), source.parameters(), strict=True):
        torch.testing.assert_close(t, s)


def test_critic_loss_falls_on_a_fixed_batch() -> None:
    torch.manual_seed(0)
    batch = _transitions(np.random.default_rng(0))
    critic = Critic(N, D, hidden=64)
    opt = torch.optim.Adam(critic.parameters(), lr=0.01)
    obs, actions = torch.as_tensor(batch.obs), torch.as_tensor(batch.actions)
    target = td_target(torch.as_tensor(batch.rewards[:, 0]), torch.as_tensor(batch.terminated),
                       torch.zeros(B), 0.95)
    losses = [critic_update(critic, opt, obs, actions, target, grad_clip=0.5) for _ in range(150)]
    assert losses[-1] < 0.1 * losses[0]
    mask = torch.zeros(B)
    mask[:8] = 1.0
    masked = critic_update(critic, opt, obs, actions, target + 100 * (1 - mask), mask)
    assert masked < losses[0]            # padded targets do not count


def test_actor_update_increases_q_on_a_fixed_batch() -> None:
    torch.manual_seed(1)
    batch = _transitions(np.random.default_rng(1))
    critic, actor = Critic(N, D), Actor(D)
    opt = torch.optim.Adam(actor.parameters(), lr=0.01)
    obs, actions = torch.as_tensor(batch.obs), torch.as_tensor(batch.actions)

    @torch.no_grad()
    def q_of_policy() -> float:
        joint = actions.clone()
        joint[:, 1] = canonical(actor(obs[:, 1]))
        return float(critic(obs, joint).mean())

    critic_before = [p.clone() for p in critic.parameters()]
    q0 = q_of_policy()
    losses = [actor_update(critic, opt, obs, actions, 1, actor.preactivation(obs[:, 1]))
              for _ in range(60)]
    assert q_of_policy() > q0 + 1e-3
    assert losses[-1] < losses[0]
    for p, p0 in zip(critic.parameters(), critic_before, strict=True):
        assert torch.equal(p, p0) and p.grad is None     # the critic is left alone


# ---- learners ---------------------------------------------------------------------------

def _small(algo: str, **kw: object) -> Hyperparameters:
    return Hyperparameters(algo=algo, hidden=32, lstm_hidden=8, seed=3, **kw)


def test_maddpg_act_update_and_determinism() -> None:
    a, b = MADDPG(N, D, _small("maddpg")), MADDPG(N, D, _small("maddpg"))
    obs = np.random.default_rng(0).normal(size=(2, 5, N, D)).astype(np.float32)
    state = a.initial_state(2)
    assert state.shape == (2, N, 0)                          # feed-forward: no state
    actions, after = a.act(obs, state)
    assert after is state                                    # passed through untouched
    assert a.observe(obs, state) is state
    assert actions.shape == (2, 5, N, 3) and np.abs(actions).max() <= 1
    np.testing.assert_array_equal(actions, b.act(obs, state)[0])
    noisy, _ = a.act(obs, state, 0.5, np.random.default_rng(4))
    np.testing.assert_array_equal(noisy, a.act(obs, state, 0.5, np.random.default_rng(4))[0])
    assert np.abs(noisy).max() <= 1 and not np.array_equal(noisy, actions)
    with pytest.raises(ValueError, match="Generator"):
        a.act(obs, state, 0.1)
    batch = _transitions(np.random.default_rng(5))
    la, lb = a.update(batch), b.update(batch)
    assert la == lb and a.updates == 1
    assert {"critic_loss", "actor_loss", "critic_loss_0", f"actor_loss_{N - 1}"} <= set(la)
    assert all(np.isfinite(v) for v in la.values())
    assert not np.array_equal(a.act(obs, state)[0], actions)


def test_maddpg_critic_loss_falls_with_repeated_updates() -> None:
    learner = MADDPG(N, D, _small("maddpg", tau=0.05))
    batch = _transitions(np.random.default_rng(6))
    losses = [learner.update(batch)["critic_loss"] for _ in range(80)]
    assert np.mean(losses[-10:]) < 0.5 * np.mean(losses[:5])


def test_mardpg_act_steps_the_state_of_every_world() -> None:
    learner = MARDPG(N, D, _small("mardpg"))
    obs = np.random.default_rng(0).normal(size=(4, N, D)).astype(np.float32)
    h = learner.initial_state(4)
    a1, h1 = learner.act(obs, h)
    a2, h2 = learner.act(obs, h1)
    assert a1.shape == (4, N, 3) and h1.shape == (4, N, 2, 8)
    assert not np.array_equal(a1, a2) and not np.array_equal(h1, h2)   # memory matters
    h_reset = learner.reset_state(h1, np.array([True, False, False, True]))
    assert (h_reset[[0, 3]] == 0).all() and np.array_equal(h_reset[1:3], h1[1:3])
    a3, _ = learner.act(obs, h_reset)
    np.testing.assert_allclose(a3[[0, 3]], a1[[0, 3]], atol=1e-6)
    np.testing.assert_array_equal(learner.observe(obs, h), h1)   # act's state, no actions
    with pytest.raises(ValueError, match="hidden"):
        learner.act(obs, h[:2])


def test_mardpg_update_ignores_padding_and_learns_on_a_fixed_batch() -> None:
    batch = _sequences(np.random.default_rng(7))
    noisy = _sequences(np.random.default_rng(7))
    pad = ~noisy.valid
    noisy.obs[pad] = 55.0
    noisy.next_obs[pad] = -9.0
    noisy.rewards[pad] = 1e3
    a, b = MARDPG(N, D, _small("mardpg")), MARDPG(N, D, _small("mardpg"))
    first = a.update(batch)
    assert first == pytest.approx(b.update(noisy), rel=1e-5, abs=1e-6)
    losses = [a.update(batch)["critic_loss"] for _ in range(60)]
    assert np.mean(losses[-10:]) < 0.5 * first["critic_loss"]


def test_mardpg_uses_the_stored_states() -> None:
    batch = _sequences(np.random.default_rng(8))
    other = _sequences(np.random.default_rng(8))
    other.next_hidden = other.next_hidden + 0.5
    a, b = MARDPG(N, D, _small("mardpg")), MARDPG(N, D, _small("mardpg"))
    assert a.update(batch)["critic_loss_0"] != b.update(other)["critic_loss_0"]


def test_make_learner_and_algo_checks() -> None:
    assert isinstance(make_learner(_small("mardpg"), N, D), MARDPG)
    learner = make_learner(_small("maddpg"), N, D)
    assert isinstance(learner, MADDPG) and learner.initial_state(1).size == 0
    assert isinstance(learner.actors.agent(0), Actor)
    assert isinstance(make_learner(_small("mardpg"), N, D).actors.agent(0), RecurrentActor)
    with pytest.raises(ValueError, match="make_learner"):
        MADDPG(N, D, _small("mardpg"))
    state = torch.random.get_rng_state()
    make_learner(_small("maddpg"), N, D)
    assert torch.equal(state, torch.random.get_rng_state())   # global RNG untouched
