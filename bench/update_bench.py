"""Milliseconds per learner update: the agent-after-agent loop against the batched networks.

``python -m bench.update_bench`` fills one replay per learner as the trainer bench does
(:class:`bench.trainer_bench.TrainerLoop`: the 3-UAV wargame, 16 worlds, default
hyperparameters, 2048 warm-up transitions, one torch thread), samples a few batches from
each, and then times, interleaved, repetition after repetition on the same batches:

- ``<algo>_loop``: the update as it ran before the networks were batched, one module and one
  Adam per network, agent after agent (:class:`bench.per_agent.PerAgentLoop`);
- ``<algo>_batched``: :meth:`Learner.update <agents.learn.learner.Learner.update>`, all N
  agents' networks as one batched module each (:mod:`agents.learn.batched`), from the same
  weights (the two make the same numbers: tests/test_batched_update.py);
- ``<algo>_shared``: the same with ``share_params`` (one actor and one critic for all
  agents, N times the rows per network);

for ``maddpg`` (``batch_size`` 1024 transitions) and ``mardpg`` (128 windows of 4 burn-in + 8
steps). Each update is timed in the CPU time of the calling thread (``time.thread_time``:
with one torch thread all of a CPU update's work runs there, and a busy machine's
preemptions are left out) and in wall time (the figure that counts on a GPU, where the
update ends by fetching its losses). It prints the median milliseconds (and quartiles) of
each, the ratios batched/loop and shared/loop of those medians, the updates per second they
mean, and the load average at the start and the end, since a shared machine's load still
moves every figure; docs/benchmarks.md has the figures.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from agents.learn.device import pick_device
from agents.learn.registry import make_learner
from bench.per_agent import PerAgentLoop
from bench.trainer_bench import ALGOS, THREADS, TrainerLoop
from launch.cli import add_device, command_parser, positive_int

REPEATS = 30
"""Timed repetitions of each variant (interleaved)."""
BATCHES = 4
"""Batches sampled per learner; repetition r uses batch r mod BATCHES."""
WARM = 3
"""Untimed updates of each variant before timing (torch's first calls allocate)."""
VARIANTS = ("loop", "batched", "shared")
"""How each learner's update is run (see the module doc)."""

Update = Callable[[Any], dict[str, float]]


def _variants(algo: str, device: torch.device) -> tuple[dict[str, Update], list[Any]]:
    """The three updates of ``algo`` on ``device`` and the batches they are timed on."""
    loop = TrainerLoop(algo)
    loop.warm_up()
    batches = [loop.builder.replay.sample(loop.learner.samples_per_update, loop.rng)
               for _ in range(BATCHES)]
    info = loop.stepper.engine.info
    batched = make_learner(loop.hparams, info.n_agents, info.obs_size, device)
    batched.load_state_dict(loop.learner.state_dict())
    shared = make_learner(dataclasses.replace(loop.hparams, share_params=True),
                          info.n_agents, info.obs_size, device)
    updates = {"loop": PerAgentLoop(batched).update, "batched": batched.update,
               "shared": shared.update}
    return {f"{algo}_{name}": updates[name] for name in VARIANTS}, batches


def measure(repeats: int = REPEATS, device: str = "cpu") -> dict[str, Any]:
    """Per-update milliseconds of every variant of both learners, interleaved."""
    where = pick_device(device)
    threads = torch.get_num_threads()
    torch.set_num_threads(THREADS)
    try:
        runs: dict[str, tuple[Update, list[Any]]] = {}
        for algo in ALGOS:
            updates, batches = _variants(algo, where)
            runs.update({name: (update, batches) for name, update in updates.items()})
        for update, batches in runs.values():
            for r in range(WARM):
                update(batches[r % BATCHES])
        cpu: dict[str, list[float]] = {name: [] for name in runs}
        wall: dict[str, list[float]] = {name: [] for name in runs}
        for r in range(repeats):
            for name, (update, batches) in runs.items():
                t, c = time.perf_counter(), time.thread_time()
                update(batches[r % BATCHES])
                cpu[name].append(1e3 * (time.thread_time() - c))
                wall[name].append(1e3 * (time.perf_counter() - t))
    finally:
        torch.set_num_threads(threads)
    timed = cpu if where.type == "cpu" else wall
    median = {name: float(np.median(v)) for name, v in timed.items()}
    return {
        "device": str(where),
        "timed_in": "thread CPU time" if where.type == "cpu" else "wall time",
        "median_ms": {k: round(v, 2) for k, v in median.items()},
        "quartiles_ms": {k: [round(float(q), 2) for q in np.percentile(v, [25, 75])]
                         for k, v in timed.items()},
        "median_cpu_ms": {k: round(float(np.median(v)), 2) for k, v in cpu.items()},
        "median_wall_ms": {k: round(float(np.median(v)), 2) for k, v in wall.items()},
        "updates_per_s": {k: round(1e3 / v, 1) for k, v in median.items()},
        "batched_over_loop": {a: round(median[f"{a}_batched"] / median[f"{a}_loop"], 3)
                              for a in ALGOS},
        "shared_over_loop": {a: round(median[f"{a}_shared"] / median[f"{a}_loop"], 3)
                             for a in ALGOS},
        "setup": {"repeats": repeats, "batches": BATCHES, "torch_threads": THREADS,
                  "torch": torch.__version__},
        "loadavg_1_5_15_end": [round(x, 2) for x in os.getloadavg()],
    }


def main(argv: list[str] | None = None) -> int:
    """Run :func:`measure` and print its figures as JSON."""
    parser = command_parser("python -m bench.update_bench", __doc__)
    parser.add_argument("--repeats", type=positive_int, default=REPEATS,
                        help="timed repetitions of each variant")
    add_device(parser)
    args = parser.parse_args(argv)
    start = [round(x, 2) for x in os.getloadavg()]
    try:
        result = measure(args.repeats, args.device)
    except ValueError as e:
        parser.exit(2, f"{parser.prog}: error: {e}\n")
    print(json.dumps({"loadavg_1_5_15_start": start, **result}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
