"""A fingerprint of the project's behaviour: frames, trained weights and evaluation numbers.

``python tests/behaviour_fingerprint.py --write`` records it in ``tests/golden/behaviour.json``;
``tests/test_behaviour_golden.py`` recomputes it and compares. The golden file was written by
the code *before* an earlier restructuring (see git history), so the test proves that the
restructured code behaves bit for bit as the old one did:

- ``frames``: SHA-256 of every wire frame of seeded in-process runs (built-in wargame and
  spread with auto-resets, the mpe engine), commands from a fixed generator; ``*_content``
  hashes what the frames say (ticks, arrays, events) rather than their wire layout, so it
  still holds where a protocol version changes the layout (taken from the same old code);
- ``training``: SHA-256 of every learner tensor, and of the checkpoint file, after MADDPG and
  fast-MARDPG updates on transitions rebuilt from those frames (experience builder, replay,
  sampling, update rules, checkpoint writer);
- ``evaluation``: the Table-1 summary of the Table-1 wargame-3 policy
  (``policies/wargame3-maddpg``, pinned: shipping another policy must not move the
  fingerprint) and of the greedy policy over seeded in-process episodes (policy loading,
  acting, metrics).

Values are bit-exact on one machine kind; the file records the CPU they were taken on.
"""

from __future__ import annotations

import hashlib
import json
import platform
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import torch
from support import arrays

from acs_bridge.local import LocalBackend
from agents.evaluation.metrics import EpisodeTracker, summarise
from agents.learn.checkpoint import save_checkpoint
from agents.learn.experience import ExperienceBuilder
from agents.learn.hparams import Hyperparameters
from agents.learn.registry import make_learner
from agents.pilots.learned import LearnedPolicy
from agents.pilots.scripted import GreedyPolicy
from sim_server.config import load_scenario
from sim_server.engine import AcsEngine
from sim_server.engines import make_engine

GOLDEN = Path(__file__).parent / "golden" / "behaviour.json"
TABLE_1_WARGAME3 = Path(__file__).parents[1] / "policies" / "wargame3-maddpg" / "policy.pt"
"""The wargame-3 policy of Table 1 (MADDPG seed 2), the one the evaluation part flies."""


def cpu_model() -> str:
    """The CPU model name (Linux), the scope of bit-exactness."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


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


def tensors_digest(state: Any) -> str:
    """SHA-256 of every tensor and number in a nested state dict, in key order."""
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
            h.update(value.detach().contiguous().numpy().tobytes())
        elif isinstance(value, int | float | bool | str) or value is None:
            h.update(f"{path}={value!r}".encode())
    walk(state, "")
    return h.hexdigest()


def content_digest(payloads: list[bytes]) -> str:
    """SHA-256 of what frames say (tick, time, every array's dtype, shape and bytes, events),
    independent of how the wire lays it out."""
    from acs_bridge.messages import frame_from_bytes
    h = hashlib.sha256()
    for payload in payloads:
        frame = frame_from_bytes(payload)
        h.update(f"{frame.sim}|{frame.tick}|{frame.time_s!r}".encode())
        named = arrays(frame)
        for name in sorted(named):
            array = np.ascontiguousarray(named[name])
            h.update(f"{name}:{array.dtype.str}:{array.shape}".encode())
            h.update(array.tobytes())
        h.update(json.dumps(frame.state.events, sort_keys=True).encode())
    return h.hexdigest()


def frames_fingerprint() -> dict[str, str]:
    """Frame digests of seeded runs on every in-process engine worth pinning."""
    runs = {
        "wargame3_k4": (LocalBackend(AcsEngine(load_scenario("wargame", agents=3), n_worlds=4)),
                        11, 700),
        "wargame4_k2": (LocalBackend(AcsEngine(load_scenario("wargame", agents=4), n_worlds=2)),
                        12, 400),
        "spread3_k3": (LocalBackend(AcsEngine(load_scenario("spread", agents=3), n_worlds=3)),
                       13, 400),
        "mpe_k2": (LocalBackend(make_engine("mpe", "simple_spread", None, 2)), 14, 120),
    }
    out = {}
    for name, (backend, seed, ticks) in runs.items():
        with backend:
            payloads = noisy_greedy_frames(backend, seed, ticks)
            out[name] = digest(payloads)
            out[f"{name}_content"] = content_digest(payloads)
    return out


def training_fingerprint() -> dict[str, str]:
    """Learner digests after updates on transitions rebuilt from seeded frames."""
    from acs_bridge.messages import frame_from_bytes
    out = {}
    backend = LocalBackend(AcsEngine(load_scenario("wargame", agents=3), n_worlds=4))
    with backend:
        frames = [frame_from_bytes(b) for b in noisy_greedy_frames(backend, 21, 300)]
        info = backend.info.engine
    for algo in ("maddpg", "mardpg"):
        hp = Hyperparameters.from_dict({"algo": algo, "seed": 5, "batch_size": 32,
                                        "buffer_size": 5000, "seq_len": 4, "burn_in": 2})
        learner = make_learner(hp, info.n_agents, info.obs_size)
        builder = ExperienceBuilder(learner, info)
        for frame in frames:
            builder.add(frame)
        rng = np.random.default_rng([hp.seed, 0])
        losses = []
        for _ in range(12):
            stats = learner.update(builder.replay.sample(learner.samples_per_update, rng))
            losses.append(stats)
        out[algo] = tensors_digest(learner.state_dict())
        with tempfile.TemporaryDirectory() as folder:
            path = save_checkpoint(Path(folder) / "policy.pt", learner, hp, {"note": "golden"})
            out[f"{algo}_checkpoint"] = hashlib.sha256(path.read_bytes()).hexdigest()
        out[f"{algo}_losses"] = hashlib.sha256(
            json.dumps(losses, sort_keys=True).encode()).hexdigest()
        out[f"{algo}_transitions"] = str(builder.transitions)
    return out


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


def fingerprint() -> dict[str, Any]:
    """The whole fingerprint (one torch thread, so results do not depend on the core count)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return {"frames": frames_fingerprint(), "training": training_fingerprint(),
                "evaluation": evaluation_fingerprint()}
    finally:
        torch.set_num_threads(threads)


def main() -> int:
    """``--write`` records the golden file; otherwise print the fingerprint."""
    result = fingerprint()
    if "--write" in sys.argv[1:]:
        GOLDEN.parent.mkdir(exist_ok=True)
        GOLDEN.write_text(json.dumps({"cpu": cpu_model(), **result}, indent=2) + "\n")
        print(f"wrote {GOLDEN}")
    else:
        print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
