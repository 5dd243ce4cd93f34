"""Milliseconds per update of MADDPG and of fast-MARDPG before and after its cheaper update.

``python -m bench.mardpg_update_bench`` fills one replay per learner as the trainer bench
does (:class:`bench.trainer_bench.TrainerLoop`: the 3-UAV wargame, 16 worlds, default
hyperparameters, 2048 warm-up transitions, one torch thread), samples a few batches from
each, and then times, interleaved, repetition after repetition on the same batches:

- ``maddpg``: :meth:`MADDPG.update <agents.learn.maddpg.MADDPG.update>` on
  ``batch_size`` (1024) transitions;
- ``mardpg_before``: :func:`reference_update`, fast-MARDPG's update as it was before
  (masked losses over all B * W window steps), on 128 windows of 4 burn-in + 8 steps;
- ``mardpg_after``: :meth:`MARDPG.update <agents.learn.mardpg.MARDPG.update>` on the same
  windows (time-major LSTMs; actor heads and critics on the loss-carrying steps only).

Each update is timed in the CPU time of the calling thread (``time.thread_time``: with one
torch thread all of an update's work runs there), which a busy machine's preemptions leave
out, and in wall time. It prints the median CPU milliseconds (and quartiles) of each, the
ratios after/before and MARDPG/MADDPG of those medians, the wall-time medians and the load
average, since a shared machine's load still moves every figure; docs/training.md ("A
cheaper fast-MARDPG update") has the figures.
"""

from __future__ import annotations

import copy
import json
import os
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from agents.learn.action_map import ACTION_SIZE, canonical
from agents.learn.mardpg import MARDPG
from agents.learn.networks import LSTMState, RecurrentActor, unpack_state
from agents.learn.replay import SequenceBatch
from bench.trainer_bench import THREADS, TrainerLoop
from launch.cli import command_parser

REPEATS = 30
"""Timed repetitions of each variant (interleaved)."""
BATCHES = 4
"""Batches sampled per learner; repetition r uses batch r mod BATCHES."""
WARM = 3
"""Untimed updates of each variant before timing (torch's first calls allocate)."""


def _batch_major_preactivation(actor: RecurrentActor, obs_seq: torch.Tensor,
                               hidden: LSTMState) -> torch.Tensor:
    """:meth:`RecurrentActor.preactivation` as it was: the input layer on the (B, T, D)
    sequences, then the LSTM as ``nn.LSTM(batch_first=True)`` runs it (transposed to
    time-major and back)."""
    features, _ = actor.lstm(actor.inp(obs_seq).transpose(0, 1), hidden)
    return actor.head(features.transpose(0, 1))


def reference_update(learner: MARDPG, batch: SequenceBatch) -> dict[str, float]:
    """fast-MARDPG's update before the cheaper one: batch-major actors, actor heads and
    critics on all B * W window steps, losses masked by ``batch.loss_mask``. The maths of
    :meth:`MARDPG.update`, bit for bit the old code's results (tests/test_mardpg_speed.py
    checks it against the golden fingerprint); kept as the baseline of this benchmark and
    of those tests."""
    obs, next_obs = learner._tensor(batch.obs), learner._tensor(batch.next_obs)
    b, w = obs.shape[:2]
    h0, h0_next = learner._tensor(batch.hidden), learner._tensor(batch.next_hidden)
    with torch.no_grad():
        next_actions = canonical(torch.stack(
            [torch.tanh(_batch_major_preactivation(a, next_obs[:, :, i],
                                                   unpack_state(h0_next[:, i])))
             for i, a in enumerate(learner.target_actors)], dim=2))

    def policy_pre(i: int) -> torch.Tensor:
        pre = _batch_major_preactivation(learner.actors[i], obs[:, :, i],
                                         unpack_state(h0[:, i]))
        return pre.reshape(b * w, ACTION_SIZE)

    flat = (b * w, learner.n_agents)
    return learner._update_agents(
        obs.reshape(*flat, learner.obs_size), learner._tensor(batch.actions).reshape(*flat, -1),
        learner._tensor(batch.rewards).reshape(flat), next_obs.reshape(*flat, learner.obs_size),
        learner._tensor(batch.terminated).reshape(-1), next_actions.reshape(*flat, -1),
        learner._tensor(batch.loss_mask).reshape(-1), policy_pre)


def _batches(loop: TrainerLoop, n: int) -> list[Any]:
    return [loop.builder.replay.sample(loop.learner.samples_per_update, loop.rng)
            for _ in range(n)]


def measure(repeats: int = REPEATS) -> dict[str, Any]:
    """Per-update milliseconds of the three variants, interleaved; see the module doc."""
    threads = torch.get_num_threads()
    torch.set_num_threads(THREADS)
    try:
        maddpg, mardpg = TrainerLoop("maddpg"), TrainerLoop("mardpg")
        for loop in (maddpg, mardpg):
            loop.warm_up()
        transitions, windows = _batches(maddpg, BATCHES), _batches(mardpg, BATCHES)
        before, after = copy.deepcopy(mardpg.learner), mardpg.learner
        variants: dict[str, tuple[Callable[[Any], Any], list[Any]]] = {
            "maddpg": (maddpg.learner.update, transitions),
            "mardpg_before": (lambda batch: reference_update(before, batch), windows),
            "mardpg_after": (after.update, windows),
        }
        wall: dict[str, list[float]] = {name: [] for name in variants}
        cpu: dict[str, list[float]] = {name: [] for name in variants}
        for update, batches in variants.values():
            for r in range(WARM):
                update(batches[r % BATCHES])
        for r in range(repeats):
            for name, (update, batches) in variants.items():
                t, c = time.perf_counter(), time.thread_time()
                update(batches[r % BATCHES])
                cpu[name].append(time.thread_time() - c)
                wall[name].append(time.perf_counter() - t)
    finally:
        torch.set_num_threads(threads)
    ms = {name: 1e3 * np.asarray(s) for name, s in cpu.items()}
    median = {name: float(np.median(v)) for name, v in ms.items()}
    wall_median = {name: round(1e3 * float(np.median(s)), 2) for name, s in wall.items()}
    loss_steps = float(np.mean([w.loss_mask.sum() for w in windows]))
    b, w = windows[0].loss_mask.shape
    return {
        "median_cpu_ms": {k: round(v, 2) for k, v in median.items()},
        "quartiles_cpu_ms": {k: [round(float(q), 2) for q in np.percentile(v, [25, 75])]
                             for k, v in ms.items()},
        "median_wall_ms": wall_median,
        "after_over_before": round(median["mardpg_after"] / median["mardpg_before"], 3),
        "mardpg_over_maddpg": {
            "before": round(median["mardpg_before"] / median["maddpg"], 2),
            "after": round(median["mardpg_after"] / median["maddpg"], 2)},
        "setup": {"repeats": repeats, "torch_threads": THREADS,
                  "maddpg_transitions": len(transitions[0].rewards),
                  "mardpg_windows": b, "window_steps": w,
                  "mardpg_loss_steps_mean": loss_steps},
        "loadavg_1_5_15": [round(x, 2) for x in os.getloadavg()],
    }


def main(argv: list[str] | None = None) -> int:
    """Run :func:`measure` and print its figures as JSON."""
    parser = command_parser("python -m bench.mardpg_update_bench", __doc__)
    parser.add_argument("--repeats", type=int, default=REPEATS,
                        help=f"timed repetitions of each variant (default {REPEATS})")
    args = parser.parse_args(argv)
    load_before = [round(x, 2) for x in os.getloadavg()]
    result = measure(args.repeats)
    result["loadavg_at_start"] = load_before
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
