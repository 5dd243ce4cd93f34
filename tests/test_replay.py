"""Replay buffers: deterministic sampling, episode-safe windows, stored LSTM states."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch

from agents.learn.hparams import Hyperparameters
from agents.learn.mardpg import MARDPG
from agents.learn.networks import unpack_state
from agents.learn.replay import ReplayBuffer, SequenceReplay

N, D, H = 2, 4, 3


def _fill_transitions(buf: ReplayBuffer, m: int, start: int = 0) -> None:
    ids = np.arange(start, start + m, dtype=np.float32)
    obs = np.broadcast_to(ids[:, None, None], (m, N, D)).copy()
    buf.add(obs, np.zeros((m, N, 3)), np.tile(ids[:, None], (1, N)), obs + 1,
            np.zeros(m), np.zeros(m))


def test_replay_sampling_is_deterministic_with_a_seeded_generator() -> None:
    buf = ReplayBuffer(100, N, D)
    _fill_transitions(buf, 60)
    a = buf.sample(32, np.random.default_rng(7))
    b = buf.sample(32, np.random.default_rng(7))
    c = buf.sample(32, np.random.default_rng(8))
    np.testing.assert_array_equal(a.obs, b.obs)
    np.testing.assert_array_equal(a.rewards, b.rewards)
    assert not np.array_equal(a.obs, c.obs)
    np.testing.assert_array_equal(a.next_obs, a.obs + 1)      # rows stay together
    assert a.obs.shape == (32, N, D) and a.actions.shape == (32, N, 3)


def test_replay_ring_overwrites_the_oldest() -> None:
    buf = ReplayBuffer(10, N, D)
    _fill_transitions(buf, 7)
    _fill_transitions(buf, 7, start=7)
    assert len(buf) == 10
    batch = buf.sample(500, np.random.default_rng(0))
    assert set(np.unique(batch.obs[:, 0, 0])) == set(range(4, 14))


def test_replay_rejects_bad_shapes() -> None:
    buf = ReplayBuffer(10, N, D)
    with pytest.raises(ValueError, match="rewards"):
        buf.add(np.zeros((2, N, D)), np.zeros((2, N, 3)), np.zeros((2,)), np.zeros((2, N, D)),
                np.zeros(2), np.zeros(2))
    with pytest.raises(ValueError, match="empty"):
        buf.sample(1, np.random.default_rng(0))


def _encoded_episodes(buf: SequenceReplay, lengths: list[list[int]], ticks: int,
                      ongoing: bool = False) -> None:
    """Play episodes of given lengths per world; obs[..., 0] = episode no., [..., 1] = step.

    The stored hidden state is filled with the step index, so a window's stored initial
    state tells which step it belongs to. Odd episodes end truncated, even ones terminated.
    """
    k = buf.n_worlds
    episode, step = np.zeros(k, int), np.zeros(k, int)
    for _ in range(ticks):
        obs = np.zeros((k, N, D), np.float32)
        obs[..., 0] = (episode * 10 + np.arange(k))[:, None]
        obs[..., 1] = step[:, None]
        length = np.array([lengths[w][episode[w] % len(lengths[w])] for w in range(k)])
        done = (step + 1 == length) & (not ongoing or episode == 0)
        hidden = np.broadcast_to(step[:, None, None, None], (k, N, 2, H)).astype(np.float32)
        buf.add(obs, hidden, np.zeros((k, N, 3)), np.zeros((k, N)), obs, hidden + 1,
                done & (episode % 2 == 0), done & (episode % 2 == 1))
        episode, step = np.where(done, episode + 1, episode), np.where(done, 0, step + 1)


def _stored_steps(buf: SequenceReplay) -> dict[float, set[float]]:
    """Episode code -> steps of it still in the buffer (read from the encoded observations)."""
    stored: dict[float, set[float]] = {}
    for w in range(buf.n_worlds):
        for slot in np.flatnonzero(buf.episode[w] >= 0):
            code, step = buf.obs[w, slot, 0, :2]
            stored.setdefault(float(code), set()).add(float(step))
    return stored


def test_windows_never_cross_episode_boundaries_and_carry_the_stored_state() -> None:
    buf = SequenceReplay(capacity=2 * 40, n_worlds=2, n_agents=N, obs_size=D, hidden_size=H,
                         seq_len=4, burn_in=3)
    _encoded_episodes(buf, [[5, 2, 9], [1, 6, 3]], ticks=55)        # ring wrapped
    stored = _stored_steps(buf)
    batch = buf.sample(2000, np.random.default_rng(3))
    assert batch.obs.shape == (2000, 7, N, D) and batch.hidden.shape == (2000, N, 2, H)
    for j in range(2000):
        valid = batch.valid[j]
        n_valid = int(valid.sum())
        assert valid[:n_valid].all() and not valid[n_valid:].any()   # padding only at the end
        code, steps = batch.obs[j, 0, 0, 0], batch.obs[j, :n_valid, 0, 1]
        assert (batch.obs[j, :n_valid, 0, 0] == code).all()
        assert (batch.episode[j, :n_valid] == batch.episode[j, 0]).all()
        assert (batch.episode[j, n_valid:] == -1).all() and (batch.obs[j, n_valid:] == 0).all()
        np.testing.assert_array_equal(np.diff(steps), 1)
        episode_steps = stored[float(code)]
        assert set(steps.tolist()) <= episode_steps
        if n_valid < 7:     # cut short only at the episode's last (or newest) stored step
            assert steps[-1] == max(episode_steps)
        # burn-in: full where the episode has the steps, else back to its oldest stored step
        burn = int(batch.burn_in[j])
        assert burn == min(3, steps[0] + burn - min(episode_steps))
        np.testing.assert_array_equal(batch.loss_mask[j], valid & (np.arange(7) >= burn))
        # the stored state at the window's first step comes with it
        assert (batch.hidden[j] == steps[0]).all() and (batch.next_hidden[j] == steps[0] + 1).all()
        ended = batch.terminated[j, :n_valid] + batch.truncated[j, :n_valid]
        assert ended[:-1].sum() == 0                                # only the last may end it


def test_burn_in_is_cut_at_the_episode_start_and_ongoing_episodes_are_sampled() -> None:
    buf = SequenceReplay(capacity=100, n_worlds=1, n_agents=N, obs_size=D, hidden_size=H,
                         seq_len=2, burn_in=3)
    _encoded_episodes(buf, [[4, 50]], ticks=10, ongoing=True)   # episode 1 still running
    batch = buf.sample(400, np.random.default_rng(0))
    first_step = batch.obs[:, 0, 0, 1]
    train_step = first_step + batch.burn_in
    np.testing.assert_array_equal(batch.burn_in, np.minimum(train_step, 3))
    ongoing = batch.obs[:, 0, 0, 0] == 10
    assert ongoing.any()
    last = batch.obs[ongoing, :, 0, 1].max(axis=1)
    assert last.max() == 5                                    # newest stored step, not beyond
    assert set(np.unique(train_step[ongoing])) == set(range(6))


def test_ring_wrap_keeps_windows_inside_what_is_stored() -> None:
    buf = SequenceReplay(capacity=8, n_worlds=1, n_agents=N, obs_size=D, hidden_size=H,
                         seq_len=2, burn_in=2)
    _encoded_episodes(buf, [[100]], ticks=20)                  # one long episode, ring full
    batch = buf.sample(300, np.random.default_rng(1))
    steps = batch.obs[:, :, 0, 1]
    assert steps[batch.valid].min() == 12 and steps[batch.valid].max() == 19
    train_start = steps[:, 0] + batch.burn_in
    np.testing.assert_array_equal(batch.burn_in, np.minimum(2, train_start - 12))
    oldest = steps[:, 0] == 12                                 # nothing older to burn in
    assert (batch.hidden[oldest] == 12).all()                  # the stored (stale) state


def test_sequence_sampling_is_deterministic() -> None:
    def sampled(seed: int) -> np.ndarray:
        buf = SequenceReplay(60, 3, N, D, H, seq_len=3, burn_in=1)
        _encoded_episodes(buf, [[4], [7], [2, 5]], ticks=15)
        return buf.sample(64, np.random.default_rng(seed)).obs

    np.testing.assert_array_equal(sampled(5), sampled(5))
    assert not np.array_equal(sampled(5), sampled(6))


def test_hidden_state_resets_at_episode_ends_and_is_carried_within_one() -> None:
    hp = Hyperparameters(algo="mardpg", hidden=16, lstm_hidden=8, seed=1)
    learner = MARDPG(N, D, hp)
    k, lengths = 2, ([3, 5, 4], [6, 2, 4])
    buf = SequenceReplay(200, k, N, D, hp.lstm_hidden, seq_len=4, burn_in=2)
    rng = np.random.default_rng(0)
    obs, hidden = rng.normal(size=(k, N, D)).astype(np.float32), learner.initial_state(k)
    step, episode = np.zeros(k, int), np.zeros(k, int)
    played: list[list[list[tuple]]] = [[[]] for _ in range(k)]
    for _ in range(20):
        actions, new_hidden = learner.act(obs, hidden)
        next_obs = rng.normal(size=(k, N, D)).astype(np.float32)
        done = np.array([step[w] + 1 == lengths[w][episode[w] % 3] for w in range(k)])
        buf.add(obs, hidden, actions, np.zeros((k, N)), next_obs, new_hidden,
                done, np.zeros(k))
        for w in range(k):
            played[w][-1].append((obs[w], hidden[w], new_hidden[w], actions[w]))
            if done[w]:
                played[w].append([])
        hidden = learner.reset_state(new_hidden, done)
        obs = np.where(done[:, None, None], rng.normal(size=(k, N, D)), next_obs)
        obs = obs.astype(np.float32)
        step, episode = np.where(done, 0, step + 1), episode + done

    actors = [learner.actors.agent(i) for i in range(N)]   # each agent's own module
    for w in range(k):
        for ep in (e for e in played[w] if e):
            assert (ep[0][1] == 0).all()                       # each episode starts from zero
            for before, after in itertools.pairwise(ep):
                np.testing.assert_array_equal(after[1], before[2])   # h_{t+1} == h'_t
                assert np.abs(after[1]).sum() > 0
            seq = torch.as_tensor(np.stack([s[0] for s in ep]))      # (T, N, D)
            for i in range(N):   # one unroll from zero over the episode == step by step
                a, state = actors[i](seq[None, :, i])
                np.testing.assert_allclose(a[0].detach().numpy(),
                                           np.stack([s[3][i] for s in ep]), atol=1e-5)
                np.testing.assert_allclose(state[0][0, 0].detach().numpy(), ep[-1][2][i, 0],
                                           atol=1e-5)

    batch = buf.sample(64, np.random.default_rng(2))
    h0 = torch.as_tensor(batch.hidden)
    for j in range(64):            # the stored state lets a window reproduce its actions
        n_valid = int(batch.valid[j].sum())
        for i in range(N):
            a, _ = actors[i](torch.as_tensor(batch.obs[j : j + 1, :n_valid, i]),
                             unpack_state(h0[j : j + 1, i]))
            np.testing.assert_allclose(a[0].detach().numpy(), batch.actions[j, :n_valid, i],
                                       atol=1e-5)
