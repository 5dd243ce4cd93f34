"""fast-MARDPG's memory, piece by piece: what its windows replay and what its critics see.

The windows are checked against what was really played: the training agent's policy plays
the memory probe, its frames go through the experience builder into the sequence replay
(the trainer's path), and a window
sampled from it, unrolled by the same actors from its stored state, must give back the
actions played at every step, the target actors from the stored next state the action of
the step after. That holds only if the builder stores each step's states in the right order
(h before x, h' after), the replay hands back the state of the window's first step (burn-in
included) and never joins two episodes, and the LSTM's batched unroll is the step-by-step
one of acting, where the policy carries each world's state from tick to tick and zeroes it
at that world's reset.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from agents.learn.action_map import canonical
from agents.learn.experience import ExperienceBuilder
from agents.learn.hparams import Hyperparameters
from agents.learn.mardpg import MARDPG, loss_steps
from agents.learn.networks import Critic, RecurrentActor, unpack_state
from agents.learn.probe import PROBE_HPARAMS, CueRecall
from agents.learn.replay import SequenceBatch, SequenceReplay
from agents.pilots.learned import LearnedPolicy

N = 2
pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _played(burn_in: int, length: int = 9, ticks: int = 80) -> tuple[MARDPG, SequenceReplay]:
    """A learner and its replay after the training agent's policy (``LearnedPolicy``, which
    carries each world's LSTM state and zeroes it at that world's reset) played ``ticks``
    ticks of the probe, every frame going through the experience builder."""
    hp = Hyperparameters.from_dict({**PROBE_HPARAMS, "algo": "mardpg", "burn_in": burn_in,
                                    "seq_len": 3, "seed": 4})
    learner = MARDPG(N, 3, hp)
    env = CueRecall(n_worlds=5, n_agents=N, length=length)
    policy, builder = LearnedPolicy(learner, env.info), ExperienceBuilder(learner, env.info)
    frame = env.reset(2)
    for _ in range(ticks):
        actions = policy.actions(frame)
        builder.add(frame)
        frame = env.step(actions)
    assert builder.gaps == 0 and builder.transitions > 0
    return learner, builder.replay


def _unrolled(actor: RecurrentActor, obs: np.ndarray, state: np.ndarray) -> np.ndarray:
    """Canonical actions of ``actor`` over (B, W, D) ``obs`` from (B, 2, H) ``state``."""
    with torch.no_grad():
        out, _ = actor(torch.from_numpy(obs), unpack_state(torch.from_numpy(state)))
        return canonical(out).numpy()


@pytest.mark.parametrize("burn_in", [0, 2])
def test_windows_replay_what_the_actors_played(burn_in: int) -> None:
    learner, replay = _played(burn_in)
    batch = replay.sample(400, np.random.default_rng(0))
    mid_episode = batch.valid[:, 0] & (batch.obs[:, 0, 0, 2] > 0)
    assert mid_episode.sum() > 100          # stored states from within an episode are used
    assert (batch.burn_in == burn_in).any() and (batch.loss_mask.sum(1) > 0).all()
    following = batch.valid[:, 1:]
    np.testing.assert_array_equal(batch.obs[:, 1:][following], batch.next_obs[:, :-1][following])
    for i in range(N):
        played = batch.actions[:, :, i]
        acted = _unrolled(learner.actors.agent(i), batch.obs[:, :, i], batch.hidden[:, i])
        np.testing.assert_allclose(acted[batch.valid], played[batch.valid], atol=2e-5)
        target = _unrolled(learner.target_actors.agent(i), batch.next_obs[:, :, i],
                           batch.next_hidden[:, i])
        np.testing.assert_allclose(target[:, :-1][following], played[:, 1:][following],
                                   atol=2e-5)


def test_a_window_never_joins_two_episodes_of_a_world() -> None:
    _, replay = _played(burn_in=2, length=3, ticks=60)
    batch = replay.sample(300, np.random.default_rng(1))
    steps = batch.obs[:, :, 0, 2]                    # progress through the episode
    for j in range(len(steps)):
        valid = steps[j][batch.valid[j]]
        np.testing.assert_allclose(np.diff(valid), 1 / 3, atol=1e-6)   # one episode, in order
    assert batch.valid.sum(1).max() == 3 and (batch.valid.sum(1) < batch.valid.shape[1]).all()


def _batch() -> SequenceBatch:
    _, replay = _played(burn_in=2)
    return replay.sample(16, np.random.default_rng(3))


def test_the_critics_see_every_actors_memory() -> None:
    hp = Hyperparameters.from_dict({**PROBE_HPARAMS, "algo": "mardpg"})
    learner = MARDPG(N, 3, hp)
    assert learner.critic_obs_size == 3 + hp.lstm_hidden
    assert learner.critics.net[0].in_features == N * (3 + hp.lstm_hidden + 3)
    batch, other = _batch(), _batch()
    other.hidden = other.hidden + np.float32(0.5)    # another memory, the same steps
    a, b = MARDPG(N, 3, hp), MARDPG(N, 3, hp)
    # the critic's regression changes with what the actors remember (Q(x, h, a)), not only
    # the actor's ascent through its action
    assert a.update(batch)["critic_loss_0"] != b.update(other)["critic_loss_0"]


def test_the_critics_memory_is_the_actors_output_without_gradient() -> None:
    learner = MARDPG(N, 3, Hyperparameters.from_dict({**PROBE_HPARAMS, "algo": "mardpg"}))
    obs = torch.zeros(4, N, 3)
    memory = torch.ones(N, 4, 16, requires_grad=True)
    view = learner._with_memory(obs, memory)
    assert view.shape == (4, N, 3 + 16) and not view.requires_grad
    np.testing.assert_array_equal(view[:, 1, 3:].numpy(), 1.0)



def test_a_state_saved_before_the_critics_saw_memory_restores_its_actors(
        caplog: pytest.LogCaptureFixture) -> None:
    hp = Hyperparameters.from_dict({**PROBE_HPARAMS, "algo": "mardpg"})
    trained, fresh = MARDPG(N, 3, hp), MARDPG(N, 3, hp)
    trained.update(_batch())
    old = trained.state_dict()
    blind = [Critic(N, 3, hidden=hp.hidden) for _ in range(N)]   # the critics of before
    old.update(critics=[c.state_dict() for c in blind],
               target_critics=[c.state_dict() for c in blind],
               critic_opts=[torch.optim.Adam(c.parameters()).state_dict() for c in blind])
    with caplog.at_level("WARNING", logger="acs.learn"):
        fresh.load_state_dict(old)
    assert "critics start afresh" in caplog.text and fresh.updates == 1
    for name, value in trained.actors.state_dict().items():
        torch.testing.assert_close(fresh.actors.state_dict()[name], value)
    assert fresh.critics.net[0].in_features == N * (3 + hp.lstm_hidden + 3)
    old["actors"] = old["actors"][:1]
    with pytest.raises(ValueError, match="actors"):
        fresh.load_state_dict(old)


def test_the_target_critics_memory_is_the_critics_one_step_on() -> None:
    learner, replay = _played(burn_in=0)           # targets still equal the actors
    batch = replay.sample(200, np.random.default_rng(5))
    window, step, _ = loss_steps(batch.loss_mask)
    memory, next_memory = learner.memories(batch, window, step)
    row = {(int(b), int(j)): m for m, (b, j) in enumerate(zip(window, step, strict=True))}
    pairs = [(row[b, j - 1], m) for (b, j), m in row.items() if j > 0 and (b, j - 1) in row]
    assert len(pairs) > 200
    before, after = (torch.tensor([p[k] for p in pairs]) for k in (0, 1))
    for i in range(N):                 # h' of a step is h of the next: the same history
        torch.testing.assert_close(next_memory[i][before], memory[i][after].detach(),
                                   rtol=1e-5, atol=1e-6)
