"""The memory probe: fast-MARDPG learns to recall a cue it saw once, MADDPG cannot.

Both learners train the same number of ticks and updates on :class:`~agents.learn.probe.CueRecall`
through the trainer's path (frames, experience builder, replay, the learner's ``update``) and
are then evaluated without noise. An actor without memory sees nothing of the cue after the
first step, so its recall there is chance (0.5) whatever it learned; the recurrent actor,
whose critics value its memory, answers right nearly every time. Before fast-MARDPG's critics
saw the actors' LSTM outputs, it stayed at chance too (0.51, 0.47, 0.48 over seeds 0-2).
"""

from __future__ import annotations

import numpy as np
import pytest

from agents.learn.hparams import Hyperparameters
from agents.learn.probe import (
    PROBE_HPARAMS,
    PROBE_TICKS,
    CueRecall,
    ProbeResult,
    evaluate_on_probe,
    train_on_probe,
)
from agents.learn.registry import make_learner

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _trained(algo: str) -> ProbeResult:
    hp = Hyperparameters.from_dict({**PROBE_HPARAMS, "algo": algo})
    return train_on_probe(hp, PROBE_TICKS)[1]


def test_the_probe_hides_the_cue_after_the_first_step() -> None:
    env = CueRecall(n_worlds=3, n_agents=2, length=4)
    frame = env.reset(7)
    assert frame.state.reset.all() and frame.applied_velocity is None
    np.testing.assert_array_equal(frame.state.obs[..., 0], env.cue)
    seen = []
    answer = np.zeros((3, 2, 3), np.float32)
    answer[..., 0] = 0.6 * env.cue
    for _ in range(4):
        frame = env.step(answer)
        seen.append(frame.state.obs[..., 0])
        np.testing.assert_allclose(frame.state.reward, 0.0, atol=1e-6)   # the best answer
    assert not np.any(seen) and frame.state.truncated.all()
    assert frame.state.episode_step.tolist() == [4, 4, 4]
    frame = env.step(-answer)                        # ended: reset, the command not applied
    assert frame.state.reset.all() and (frame.state.reward == 0).all()
    np.testing.assert_array_equal(frame.state.obs[..., 0], env.cue)
    wrong = np.zeros_like(answer)
    wrong[..., 0] = -0.6 * env.cue
    np.testing.assert_allclose(env.step(wrong).state.reward, -1.44, rtol=1e-5)


def test_an_untrained_actor_is_at_chance() -> None:
    hp = Hyperparameters.from_dict({**PROBE_HPARAMS, "algo": "mardpg"})
    result = evaluate_on_probe(make_learner(hp, 2, 3), CueRecall())
    assert abs(result.recall - 0.5) < 0.1 and result.updates == 0


def test_fast_mardpg_solves_the_memory_probe() -> None:
    result = _trained("mardpg")
    assert result.first_step > 0.95
    assert result.recall > 0.9, result
    assert result.updates > 900


def test_maddpg_cannot_solve_the_memory_probe() -> None:
    result = _trained("maddpg")
    assert result.first_step > 0.95, result     # it learns what it can see ...
    assert abs(result.recall - 0.5) < 0.1, result   # ... and nothing it would have to remember
    assert result.updates > 900

