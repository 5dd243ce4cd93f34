"""fast-MARDPG's cheaper update learns what the update before it learned.

:func:`bench.mardpg_update_bench.reference_update` is the update as it was (actor heads and
critics on all B * W window steps, masked losses); :meth:`MARDPG.update` now leaves the steps
without a loss out. Same batches, same seed: same losses and parameters to float tolerance.

That the reference is the old update is checked against numbers the old code gave: on any
CPU, the losses of the golden training run to :data:`~portable_compare.LOSS_REL`
(``tests/golden/mardpg_old_update.json``, taken by running the code before the change); bit
for bit only on the CPU model the old digests were taken on, since torch's float32 kernels
round differently on others. The tolerant check pins the reference to the old code but
cannot tell it from the new update (their losses differ by under 1e-6 relative).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from behaviour_fingerprint import cpu_model, one_torch_thread, train, training_fingerprint
from portable_compare import losses_errors

from agents.learn.hparams import Hyperparameters
from agents.learn.mardpg import MARDPG, loss_steps
from agents.learn.replay import SequenceBatch, SequenceReplay, Steps
from bench.mardpg_update_bench import reference_update

N, D, H = 3, 6, 8
TOL = dict(rtol=1e-5, atol=1e-6)
OLD_DIGESTS = {
    "mardpg": "083576ada18ef5510e1cb59ca2c06aa8823b395aba89c8bc1cb8efb5f1cc18fa",
    "mardpg_losses": "c68209085dd11c60cf00a63da54c937356400c852bbb7718c3ae1a8884be94ac",
}
"""fast-MARDPG's entries of tests/golden/behaviour.json as the code before the change gave
them (learner state and losses after 12 updates of the golden run)."""
OLD_DIGESTS_CPU = "Intel(R) Xeon(R) Processor"
"""The CPU they were taken on (bit-for-bit results depend on it)."""
OLD_LOSSES = Path(__file__).parent / "golden" / "mardpg_old_update.json"
"""The losses of the golden run's 12 fast-MARDPG updates as the code before the change gave
them (on an AMD EPYC, where that code and the reference also agree bit for bit)."""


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
    return {f"{k}.{i}.{name}": t for k in ("actors", "critics", "target_actors",
                                           "target_critics")
            for i, m in enumerate(getattr(learner, k)) for name, t in m.state_dict().items()}


def _assert_same(old: MARDPG, new: MARDPG) -> None:
    a, b = _params(old), _params(new)
    assert a.keys() == b.keys()
    for name in a:
        torch.testing.assert_close(b[name], a[name], **TOL, msg=name)
    for o_old, o_new in zip(old.actor_opts + old.critic_opts, new.actor_opts + new.critic_opts,
                            strict=True):
        for s_old, s_new in zip(o_old.state.values(), o_new.state.values(), strict=True):
            for key in ("exp_avg", "exp_avg_sq"):
                torch.testing.assert_close(s_new[key], s_old[key], **TOL)


@pytest.mark.parametrize("burn_in", [0, 2])
def test_update_matches_the_reference_over_several_updates(burn_in: int) -> None:
    hp = _hparams(burn_in=burn_in)
    old, new = MARDPG(N, D, hp), MARDPG(N, D, hp)
    batches = _batches(hp, 6)
    assert any(b.loss_mask.min() == 0 for b in batches)   # steps without a loss do occur
    for batch in batches:
        expected = reference_update(old, batch)
        got = new.update(batch)
        assert got.keys() == expected.keys()
        assert got == pytest.approx(expected, rel=1e-5, abs=1e-6)
    assert new.updates == old.updates == len(batches)
    _assert_same(old, new)


def test_update_matches_the_reference_with_a_weighted_or_empty_mask() -> None:
    hp = _hparams()
    batch = _batches(hp, 1)[0]
    weighted = SequenceBatch(**{**batch.__dict__,
                                "loss_mask": batch.loss_mask * np.float32(0.5)})
    empty = SequenceBatch(**{**batch.__dict__, "loss_mask": np.zeros_like(batch.loss_mask)})
    for b in (weighted, empty):
        old, new = MARDPG(N, D, hp), MARDPG(N, D, hp)
        assert new.update(b) == pytest.approx(reference_update(old, b), rel=1e-5, abs=1e-6)
        _assert_same(old, new)


def test_loss_steps_picks_the_masked_positions() -> None:
    mask = np.array([[0, 1, 1], [1, 0, 0]], np.float32)
    window, step, weights = loss_steps(mask)
    assert window.tolist() == [0, 0, 1] and step.tolist() == [1, 2, 0] and weights is None
    _, _, weights = loss_steps(mask * 2)
    assert weights is not None and weights.tolist() == [2.0, 2.0, 2.0]
    window, step, weights = loss_steps(np.zeros((2, 2), np.float32))
    assert window.tolist() == [0, 0, 1, 1] and weights is not None and not weights.any()


def test_the_reference_gives_the_old_updates_losses_on_any_cpu(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(MARDPG, "update", reference_update)
    with one_torch_thread():
        losses = train("mardpg").losses
    old = json.loads(OLD_LOSSES.read_text())["losses"]
    assert losses_errors("reference update", losses, old) == []


def test_the_reference_is_the_old_update_bit_for_bit(monkeypatch: pytest.MonkeyPatch) -> None:
    if cpu_model() != OLD_DIGESTS_CPU:
        pytest.skip(f"the old update's digests (learner state and losses) not compared: they "
                    f"were taken on {OLD_DIGESTS_CPU!r}, this is {cpu_model()!r}, and torch's "
                    "float32 kernels round differently per CPU; the losses are compared to a "
                    "tolerance instead")
    monkeypatch.setattr(MARDPG, "update", reference_update)
    with one_torch_thread():
        now = training_fingerprint()
    assert {k: now[k] for k in OLD_DIGESTS} == OLD_DIGESTS
