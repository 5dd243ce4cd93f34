"""A fingerprint of the project's behaviour: frames, trained weights and evaluation numbers.

``python tests/behaviour_fingerprint.py --write`` records all of it in
``tests/golden/behaviour.json`` with the CPU it ran on; ``--write-portable`` records only the
portable part (below), on any CPU, and refuses when what it shares with the recorded values
differs. ``tests/test_behaviour_golden.py`` recomputes it and compares. The file was written
by the code before the project's modules were reorganised (see git history), so the test
proves the reorganised code behaves as the old one did. It is taken from seeded in-process
runs: frames of the built-in wargame and spread (with auto-resets) and of the mpe engine,
commands from a fixed generator; MADDPG and fast-MARDPG updates on transitions rebuilt from
such frames (experience builder, replay, sampling, update rules, checkpoint writer); the
Table-1 wargame-3 policy (``policies/wargame3-maddpg``, pinned: shipping another policy must
not move the fingerprint) and the greedy policy flying seeded episodes (policy loading,
acting, metrics).

**Bit for bit** (``frames``, ``training``, ``evaluation``): SHA-256 of every wire frame
(``*_content``: of what the frames say, independent of the wire layout), of every learner
tensor, of the checkpoint file and of the losses, and the Table-1 summaries. These hold only
where the float kernels are the ones they were taken with:

- the frame digests where numpy runs the same SIMD kernel for each float ufunc
  (``numpy_kernels``): the AVX-512 and AVX2 kernels of ``sin``, ``cos``, ``arctan2``...
  differ in the last bit of positions, which changes the digests and nothing discrete;
- the training digests and the Table-1 policy's summary only on the CPU model recorded
  (``cpu``): torch's float32 kernels round differently on other CPUs (MKL's among them:
  ``MKL_CBWR=COMPATIBLE`` alone moves them), so the learners' bits differ, and the policy's
  episodes, which feed each action into the next observation, diverge after a last-bit
  difference in one action (the same code flies 16 episodes on the recorded Xeon, 20 on an
  AMD EPYC, 18 there with ``MKL_CBWR=COMPATIBLE``).

**Portable** (``portable``, and the greedy summary and transition counts above): what those
float differences cannot move, compared on every CPU:

- frames: a digest of everything discrete (ticks, times, integer and boolean arrays, where
  float arrays are finite, every array's dtype and shape, events), and each float array's L1
  norm over the run, to 1e-9 relative;
- training: the transitions built, the losses of every update to 1e-4 relative, and the
  checkpoint's layout (header, hyperparameters, every tensor's name, dtype and shape);
- evaluation: the greedy policy's summary (numpy only: every episode's outcome exactly, the
  means to a relative 1e-12); the SHA-256 of the Table-1 checkpoint file, and its actions
  answering the ``wargame3_k4`` frames open loop (:func:`portable_actions`), to 1e-4.

:mod:`portable_compare` holds the tolerances and why they are safe.
"""

from __future__ import annotations

import functools
import hashlib
import json
import sys
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.lib.introspect import opt_func_info
from portable_compare import ACTION_EVERY, golden_overlap_errors
from support import arrays

from acs_bridge.engine import EngineInfo
from acs_bridge.local import LocalBackend
from acs_bridge.messages import Frame, frame_from_bytes
from agents.evaluation.metrics import EpisodeTracker, summarise
from agents.learn.checkpoint import save_checkpoint
from agents.learn.experience import ExperienceBuilder
from agents.learn.hparams import Hyperparameters
from agents.learn.learner import Learner
from agents.learn.registry import make_learner
from agents.pilots.learned import LearnedPolicy
from agents.pilots.scripted import GreedyPolicy
from bench.environment import cpu_model
from sim_server.config import load_scenario
from sim_server.engine import AcsEngine
from sim_server.engines import make_engine

GOLDEN = Path(__file__).parent / "golden" / "behaviour.json"
TABLE_1_WARGAME3 = Path(__file__).parents[1] / "policies" / "wargame3-maddpg" / "policy.pt"
"""The wargame-3 policy of Table 1 (MADDPG seed 2), the one the evaluation part flies."""
ACTIONS_RUN = "wargame3_k4"
"""The frame run the Table-1 policy answers open loop (portable actions)."""


@contextmanager
def one_torch_thread() -> Iterator[None]:
    """Run torch on one thread (so results do not depend on the core count)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)


def numpy_kernels() -> dict[str, str]:
    """The SIMD target numpy runs each float32 and float64 ufunc loop with on this CPU."""
    out = {}
    for dtype in ("float32", "float64"):
        for name, loops in opt_func_info(signature=dtype).items():
            out.update({f"{name}:{sig}": loop["current"] for sig, loop in loops.items()})
    return dict(sorted(out.items()))


def noisy_greedy_frames(backend: LocalBackend, seed: int, ticks: int) -> list[bytes]:
    """Wire bytes of ``ticks`` steps of a greedy policy with seeded noise on its commands
    (random commands on an engine the greedy policy cannot read)."""
    info = backend.info.engine
    rng = np.random.default_rng(seed)
    try:
        greedy = GreedyPolicy(info).act
    except ValueError:
        def greedy(obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            k, n = obs.shape[:2]
            return np.full((k, n), info.v_max), rng.normal(size=(k, n, 3))
    frame = backend.reset(seed=seed)
    frames = [frame.to_bytes()]
    for _ in range(ticks):
        speed, direction = greedy(np.asarray(frame.state.obs))
        speed = np.clip(speed * rng.uniform(0.4, 1.0, speed.shape), info.v_min, info.v_max)
        direction = direction + rng.normal(0.0, 0.6, direction.shape)
        direction[..., 2] = 0.0
        frame = backend.step(speed, direction)
        frames.append(frame.to_bytes())
    return frames


def digest(chunks: list[bytes]) -> str:
    """SHA-256 over a list of byte strings."""
    h = hashlib.sha256()
    for chunk in chunks:
        h.update(len(chunk).to_bytes(8, "little"))
        h.update(chunk)
    return h.hexdigest()


def tensors_digest(state: Any, values: bool = True) -> str:
    """SHA-256 of every tensor and number in a nested state dict, in key order; without
    ``values``, of each tensor's dtype and shape instead of its bytes."""
    h = hashlib.sha256()

    def walk(value: Any, path: str) -> None:
        if isinstance(value, dict):
            for key in sorted(value, key=str):
                walk(value[key], f"{path}/{key}")
        elif isinstance(value, list | tuple):
            for i, item in enumerate(value):
                walk(item, f"{path}/{i}")
        elif isinstance(value, torch.Tensor):
            h.update(path.encode())
            h.update(value.detach().contiguous().numpy().tobytes() if values
                     else f"{value.dtype}{tuple(value.shape)}".encode())
        elif isinstance(value, int | float | bool | str) or value is None:
            h.update(f"{path}={value!r}".encode())
    walk(state, "")
    return h.hexdigest()


def _frames_digest(payloads: list[bytes],
                   floats: Callable[[str, np.ndarray], bytes] | None) -> str:
    """SHA-256 of what frames say (tick, time, every array's dtype, shape and bytes,
    events); ``floats``, if given, says what of a float array to digest instead of its
    bytes."""
    h = hashlib.sha256()
    for payload in payloads:
        frame = frame_from_bytes(payload)
        h.update(f"{frame.sim}|{frame.tick}|{frame.time_s!r}".encode())
        named = arrays(frame)
        for name in sorted(named):
            array = np.ascontiguousarray(named[name])
            h.update(f"{name}:{array.dtype.str}:{array.shape}".encode())
            if floats is not None and array.dtype.kind == "f":
                h.update(floats(name, array))
            else:
                h.update(array.tobytes())
        h.update(json.dumps(frame.state.events, sort_keys=True).encode())
    return h.hexdigest()


def content_digest(payloads: list[bytes]) -> str:
    """SHA-256 of what frames say, independent of how the wire lays it out."""
    return _frames_digest(payloads, None)


def portable_frames(payloads: list[bytes]) -> dict[str, Any]:
    """A run's frames as CPUs cannot change them: a digest of everything discrete (float
    arrays count by where they are finite) and the L1 norm of every float array."""
    l1: dict[str, float] = {}

    def floats(name: str, array: np.ndarray) -> bytes:
        finite = np.isfinite(array)
        l1[name] = l1.get(name, 0.0) + float(np.abs(array[finite], dtype=np.float64).sum())
        return finite.tobytes()
    discrete = _frames_digest(payloads, floats)
    return {"discrete": discrete, "float_l1": l1}


def _wargame3_k4() -> LocalBackend:
    return LocalBackend(AcsEngine(load_scenario("wargame", agents=3), n_worlds=4))


def frame_runs() -> dict[str, list[bytes]]:
    """Wire frames of seeded runs on every in-process engine worth pinning."""
    runs = {
        ACTIONS_RUN: (_wargame3_k4(), 11, 700),
        "wargame4_k2": (LocalBackend(AcsEngine(load_scenario("wargame", agents=4), n_worlds=2)),
                        12, 400),
        "spread3_k3": (LocalBackend(AcsEngine(load_scenario("spread", agents=3), n_worlds=3)),
                       13, 400),
        "mpe_k2": (LocalBackend(make_engine("mpe", "simple_spread", None, 2)), 14, 120),
    }
    out = {}
    for name, (backend, seed, ticks) in runs.items():
        with backend:
            out[name] = noisy_greedy_frames(backend, seed, ticks)
    return out


def frames_fingerprint(runs: dict[str, list[bytes]]) -> dict[str, str]:
    """Wire and content digests of every run."""
    out = {}
    for name, payloads in runs.items():
        out[name] = digest(payloads)
        out[f"{name}_content"] = content_digest(payloads)
    return out


@functools.cache
def _training_frames() -> tuple[tuple[Frame, ...], EngineInfo]:
    with _wargame3_k4() as backend:
        frames = tuple(frame_from_bytes(b) for b in noisy_greedy_frames(backend, 21, 300))
        return frames, backend.info.engine


@dataclass(frozen=True)
class Trained:
    """A learner after the golden training run."""

    learner: Learner
    hparams: Hyperparameters
    losses: list[dict[str, float]]
    """What each of the 12 updates returned."""
    transitions: int
    """Transitions the experience builder made of the frames."""


def train(algo: str) -> Trained:
    """12 updates of ``algo`` on transitions rebuilt from seeded frames."""
    frames, info = _training_frames()
    hp = Hyperparameters.from_dict({"algo": algo, "seed": 5, "batch_size": 32,
                                    "buffer_size": 5000, "seq_len": 4, "burn_in": 2})
    learner = make_learner(hp, info.n_agents, info.obs_size)
    builder = ExperienceBuilder(learner, info)
    for frame in frames:
        builder.add(frame)
    rng = np.random.default_rng([hp.seed, 0])
    losses = [learner.update(builder.replay.sample(learner.samples_per_update, rng))
              for _ in range(12)]
    return Trained(learner, hp, losses, builder.transitions)


def _training_parts() -> tuple[dict[str, str], dict[str, Any]]:
    """(bit-for-bit digests, portable values) of both learners after the training run."""
    exact, portable = {}, {}
    for algo in ("maddpg", "mardpg"):
        trained = train(algo)
        with tempfile.TemporaryDirectory() as folder:
            path = save_checkpoint(Path(folder) / "policy.pt", trained.learner, trained.hparams,
                                   {"note": "golden"})
            checkpoint = path.read_bytes()
            layout = tensors_digest(torch.load(path, weights_only=True), values=False)
        exact[algo] = tensors_digest(trained.learner.state_dict())
        exact[f"{algo}_checkpoint"] = hashlib.sha256(checkpoint).hexdigest()
        exact[f"{algo}_losses"] = hashlib.sha256(
            json.dumps(trained.losses, sort_keys=True).encode()).hexdigest()
        exact[f"{algo}_transitions"] = str(trained.transitions)
        portable[algo] = {"losses": trained.losses, "checkpoint_layout": layout}
    return exact, portable


def training_fingerprint() -> dict[str, str]:
    """Learner digests after updates on transitions rebuilt from seeded frames."""
    return _training_parts()[0]


def _evaluate(act: Any, backend: LocalBackend, seed: int, ticks: int) -> dict[str, Any]:
    tracker = EpisodeTracker(backend.info.engine.n_targets)
    frame = backend.reset(seed=seed)
    tracker.add(frame)
    for _ in range(ticks):
        frame = backend.step(*act(frame))
        tracker.add(frame)
    return summarise(tracker.records)


def evaluation_fingerprint() -> dict[str, Any]:
    """Evaluation summaries of the Table-1 wargame-3 policy and the greedy policy."""
    scenario = load_scenario("wargame", agents=3)
    out = {}
    with LocalBackend(AcsEngine(scenario, n_worlds=8)) as backend:
        policy = LearnedPolicy.from_checkpoint(TABLE_1_WARGAME3, backend.info.engine)
        out["shipped_wargame3"] = _evaluate(policy.act_frame, backend, 31, 1200)
    with LocalBackend(AcsEngine(scenario, n_worlds=8)) as backend:
        greedy = GreedyPolicy(backend.info.engine)
        out["greedy_wargame3"] = _evaluate(lambda f: greedy.act(np.asarray(f.state.obs)),
                                           backend, 32, 600)
    return json.loads(json.dumps(out))   # plain JSON types, as the golden file holds


def portable_actions(payloads: list[bytes]) -> dict[str, Any]:
    """The Table-1 policy's checkpoint digest and its actions answering ``payloads`` in
    order (open loop): every :data:`ACTION_EVERY`-th frame's, and the L1 norm of all."""
    frames = [frame_from_bytes(p) for p in payloads]
    with _wargame3_k4() as backend:
        policy = LearnedPolicy.from_checkpoint(TABLE_1_WARGAME3, backend.info.engine)
    answers = [policy.actions(frame) for frame in frames]
    return {"checkpoint_sha256": hashlib.sha256(TABLE_1_WARGAME3.read_bytes()).hexdigest(),
            "ticks": [frames[i].tick for i in range(0, len(frames), ACTION_EVERY)],
            "actions": [answers[i].tolist() for i in range(0, len(frames), ACTION_EVERY)],
            "l1": float(sum(np.abs(a, dtype=np.float64).sum() for a in answers))}


def fingerprint() -> dict[str, Any]:
    """The whole fingerprint, bit-for-bit parts and portable part (on one torch thread)."""
    with one_torch_thread():
        runs = frame_runs()
        exact_training, portable_training = _training_parts()
        return {"frames": frames_fingerprint(runs), "training": exact_training,
                "evaluation": evaluation_fingerprint(),
                "portable": {"frames": {name: portable_frames(p) for name, p in runs.items()},
                             "training": portable_training,
                             "actions": portable_actions(runs[ACTIONS_RUN])}}


def main() -> int:
    """``--write`` records the golden file, ``--write-portable`` its portable part only;
    otherwise print the fingerprint."""
    result = fingerprint()
    if "--write" in sys.argv[1:]:
        GOLDEN.parent.mkdir(exist_ok=True)
        GOLDEN.write_text(json.dumps({"cpu": cpu_model(), "numpy_kernels": numpy_kernels(),
                                      **result}, indent=2) + "\n")
        print(f"wrote {GOLDEN}")
    elif "--write-portable" in sys.argv[1:]:
        golden = json.loads(GOLDEN.read_text())
        errors = golden_overlap_errors(result, golden, numpy_kernels())
        if errors:
            print("not written: this code disagrees with the recorded values:\n  "
                  + "\n  ".join(errors), file=sys.stderr)
            return 1
        golden["portable"] = result["portable"]
        if "numpy_kernels" not in golden:   # the kernels that reproduced the frame digests
            golden["numpy_kernels"] = numpy_kernels()
        GOLDEN.write_text(json.dumps(golden, indent=2) + "\n")
        print(f"wrote the portable part of {GOLDEN}")
    else:
        print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
