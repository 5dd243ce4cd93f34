"""fast-MARDPG's cheaper update learns what the masked update over every window step learns.

:meth:`MARDPG.update` runs the actors' heads and the critics only on the window steps that
carry a loss (:func:`~agents.learn.mardpg.loss_steps`). :func:`all_steps_update` is the same
update with every one of the B * W steps kept, the others weighted by zero (masked losses),
as the update was first written. Same batches, same seed: same losses and parameters to
float tolerance.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from agents.learn import mardpg
from agents.learn.hparams import Hyperparameters
from agents.learn.mardpg import MARDPG, loss_steps
from agents.learn.replay import SequenceBatch, SequenceReplay, Steps

N, D, H = 3, 6, 8
TOL = dict(rtol=1e-5, atol=1e-6)


def _every_step(loss_mask: np.ndarray) -> tuple[torch.Tensor, torch.Tensor, np.ndarray]:
    """All B * W positions of ``loss_mask``, weighted by it."""
    b, w = np.shape(loss_mask)
    window, step = np.divmod(np.arange(b * w), w)
    return (torch.from_numpy(window), torch.from_numpy(step),
            np.asarray(loss_mask, np.float32).reshape(-1))


def all_steps_update(learner: MARDPG, batch: SequenceBatch) -> dict[str, float]:
    """:meth:`MARDPG.update` with heads and critics on every window step, masked losses."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(mardpg, "loss_steps", _every_step)
        return learner.update(batch)


def _hparams(**kw: object) -> Hyperparameters:
    base = {"algo": "mardpg", "hidden": 16, "lstm_hidden": H, "batch_size": 48, "seq_len": 4,
            "burn_in": 2, "buffer_size": 2000, "seed": 3}
    return Hyperparameters.from_dict({**base, **kw})


def _replay(hp: Hyperparameters, worlds: int = 4, ticks: int = 60) -> SequenceReplay:
    """A sequence replay filled with random steps, episodes of varied lengths."""
    rng = np.random.default_rng(11)
    replay = SequenceReplay(hp.buffer_size, worlds, N, D, H, hp.seq_len, hp.burn_in)
    state = np.zeros((worlds, N, 2, H), np.float32)
    for _ in range(ticks):
        next_state = rng.normal(0, 0.3, state.shape).astype(np.float32)
        ended = (rng.random(worlds) < 0.08).astype(np.float32)
        replay.add_steps(Steps(
            worlds=np.arange(worlds), obs=rng.normal(size=(worlds, N, D)).astype(np.float32),
            state=state, actions=rng.uniform(-1, 1, (worlds, N, 3)).astype(np.float32),
            rewards=rng.normal(size=(worlds, N)).astype(np.float32),
            next_obs=rng.normal(size=(worlds, N, D)).astype(np.float32),
            next_state=next_state, terminated=ended, truncated=np.zeros(worlds, np.float32)))
        state = np.where(ended[:, None, None, None] > 0, 0.0, next_state).astype(np.float32)
    return replay


def _batches(hp: Hyperparameters, n: int) -> list[SequenceBatch]:
    replay, rng = _replay(hp), np.random.default_rng(5)
    return [replay.sample(max(1, hp.batch_size // hp.seq_len), rng) for _ in range(n)]


def _params(learner: MARDPG) -> dict[str, torch.Tensor]:
    state = learner.state_dict()
    return {f"{k}.{i}.{name}": t for k in ("actors", "critics", "target_actors",
                                           "target_critics")
            for i, m in enumerate(state[k]) for name, t in m.items()}


def _assert_same(old: MARDPG, new: MARDPG) -> None:
    a, b = _params(old), _params(new)
    assert a.keys() == b.keys()
    for name in a:
        torch.testing.assert_close(b[name], a[name], **TOL, msg=name)
    for o_old, o_new in zip((old.actor_opt, old.critic_opt), (new.actor_opt, new.critic_opt),
                            strict=True):
        for s_old, s_new in zip(o_old.state.values(), o_new.state.values(), strict=True):
            for key in ("exp_avg", "exp_avg_sq"):
                torch.testing.assert_close(s_new[key], s_old[key], **TOL)


@pytest.mark.parametrize("burn_in", [0, 2])
def test_update_matches_the_all_steps_update_over_several_updates(burn_in: int) -> None:
    hp = _hparams(burn_in=burn_in)
    old, new = MARDPG(N, D, hp), MARDPG(N, D, hp)
    batches = _batches(hp, 6)
    assert any(b.loss_mask.min() == 0 for b in batches)   # steps without a loss do occur
    for batch in batches:
        expected = all_steps_update(old, batch)
        got = new.update(batch)
        assert got.keys() == expected.keys()
        assert got == pytest.approx(expected, rel=1e-5, abs=1e-6)
    assert new.updates == old.updates == len(batches)
    _assert_same(old, new)


def test_update_matches_the_all_steps_update_with_a_weighted_or_empty_mask() -> None:
    hp = _hparams()
    batch = _batches(hp, 1)[0]
    weighted = SequenceBatch(**{**batch.__dict__,
                                "loss_mask": batch.loss_mask * np.float32(0.5)})
    empty = SequenceBatch(**{**batch.__dict__, "loss_mask": np.zeros_like(batch.loss_mask)})
    for b in (weighted, empty):
        old, new = MARDPG(N, D, hp), MARDPG(N, D, hp)
        assert new.update(b) == pytest.approx(all_steps_update(old, b), rel=1e-5, abs=1e-6)
        _assert_same(old, new)


def test_loss_steps_picks_the_masked_positions() -> None:
    mask = np.array([[0, 1, 1], [1, 0, 0]], np.float32)
    window, step, weights = loss_steps(mask)
    assert window.tolist() == [0, 0, 1] and step.tolist() == [1, 2, 0] and weights is None
    _, _, weights = loss_steps(mask * 2)
    assert weights is not None and weights.tolist() == [2.0, 2.0, 2.0]
    window, step, weights = loss_steps(np.zeros((2, 2), np.float32))
    assert window.tolist() == [0, 0, 1, 1] and weights is not None and not weights.any()

