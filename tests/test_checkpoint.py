"""Checkpoints: round trip, atomic writes under crashes, clear errors on bad files."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import torch

from acs_bridge.engine import EngineInfo, ObservationField
from agents.learn import checkpoint as ckpt
from agents.learn.checkpoint import (
    CheckpointError,
    check_compatible,
    load_checkpoint,
    meta_from_info,
    save_checkpoint,
    sidecar_path,
)
from agents.learn.hparams import Hyperparameters
from agents.learn.registry import make_learner
from agents.learn.replay import TransitionBatch

N, D = 2, 5


def _info(v_max: float = 40.0, extra: int = 0) -> EngineInfo:
    fields = (ObservationField("self_vel", 2, "1/v_max", "own velocity"),
              ObservationField("target_rel", 3 + extra, "km", "targets"))
    return EngineInfo(engine="test", scenario="unit", agents=("uav0", "uav1"), n_worlds=1,
                      n_radars=0, n_targets=1, dt=1.0, max_steps=10, origin=(0.0, 0.0, 0.0),
                      observation=fields, v_min=10.0, v_max=v_max)


def _learner(algo: str, seed: int = 0):
    return make_learner(Hyperparameters(algo=algo, hidden=16, lstm_hidden=8, seed=seed), N, D)


def _batch() -> TransitionBatch:
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(32, N, D)).astype(np.float32)
    return TransitionBatch(obs=obs, actions=np.clip(rng.normal(size=(32, N, 3)), -1, 1),
                           rewards=obs[:, :, 0], next_obs=obs[::-1].copy(),
                           terminated=np.zeros(32), truncated=np.zeros(32))


@pytest.mark.parametrize("algo", ["maddpg", "mardpg"])
def test_round_trip_gives_identical_actions(tmp_path: Path, algo: str) -> None:
    learner = _learner(algo)
    if algo == "maddpg":
        learner.update(_batch())
    meta = {**meta_from_info(_info()), "episodes": 12}
    path = save_checkpoint(tmp_path / "run" / "policy.pt", learner, learner.hparams, meta)
    loaded = load_checkpoint(path)
    assert loaded.hparams == learner.hparams and loaded.meta == meta
    assert loaded.learner.updates == learner.updates
    obs = np.random.default_rng(1).normal(size=(3, N, D)).astype(np.float32)
    h = learner.initial_state(3)
    for _ in range(3):
        (a1, h1), (a2, h2) = learner.act(obs, h), loaded.learner.act(obs, h)
        np.testing.assert_array_equal(a1, a2)
        np.testing.assert_array_equal(h1, h2)
        h = h1
    if algo == "maddpg":   # optimiser state came back too: the next update is the same
        assert loaded.learner.update(_batch()) == learner.update(_batch())
    side = json.loads(sidecar_path(path).read_text())
    assert side["hparams"] == learner.hparams.to_dict() and side["meta"] == meta
    assert side["architecture"] == {"algo": algo, "n_agents": N, "obs_size": D, "action_size": 3}
    assert side["weights"] == "policy.pt" and len(side["sha256"]) == 64
    check_compatible(loaded.meta, _info())


def _assert_previous_intact(path: Path, reference: np.ndarray) -> None:
    obs, learner = np.ones((1, N, D), np.float32), load_checkpoint(path).learner
    np.testing.assert_array_equal(learner.act(obs, learner.initial_state(1))[0], reference)
    assert not [p for p in path.parent.iterdir() if p.name.endswith(".tmp")]


def test_crash_in_replace_leaves_the_previous_checkpoint(tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "policy.pt"
    old = _learner("maddpg", seed=0)
    save_checkpoint(path, old, old.hparams, {})
    reference = old.act(np.ones((1, N, D), np.float32), old.initial_state(1))[0]
    new = _learner("maddpg", seed=1)

    def crash(*_: object) -> None:
        raise OSError("power cut")

    monkeypatch.setattr(ckpt.os, "replace", crash)
    with pytest.raises(OSError, match="power cut"):
        save_checkpoint(path, new, new.hparams, {})
    monkeypatch.undo()
    _assert_previous_intact(path, reference)


def test_crash_while_writing_leaves_the_previous_checkpoint(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "policy.pt"
    old = _learner("mardpg", seed=0)
    save_checkpoint(path, old, old.hparams, {})
    reference = old.act(np.ones((1, N, D), np.float32), old.initial_state(1))[0]
    real_fsync = os.fsync

    def crash_after_half(fd: int) -> None:      # the temp file holds half the bytes
        size = os.fstat(fd).st_size
        os.ftruncate(fd, size // 2)
        real_fsync(fd)
        raise OSError("disk gone")

    monkeypatch.setattr(ckpt.os, "fsync", crash_after_half)
    new = _learner("mardpg", seed=1)
    with pytest.raises(OSError, match="disk gone"):
        save_checkpoint(path, new, new.hparams, {})
    monkeypatch.undo()
    obs = np.ones((1, N, D), np.float32)
    loaded = load_checkpoint(path).learner
    np.testing.assert_array_equal(loaded.act(obs, loaded.initial_state(1))[0], reference)
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


@pytest.mark.e2e
def test_killed_writer_never_leaves_a_broken_file(tmp_path: Path) -> None:
    path = tmp_path / "policy.pt"
    script = textwrap.dedent(f"""
        import sys
        from agents.learn.checkpoint import save_checkpoint
        from agents.learn.hparams import Hyperparameters
        from agents.learn.registry import make_learner
        hp = Hyperparameters(hidden=256, seed=0)
        learner = make_learner(hp, 4, 40)
        i = 0
        while True:
            save_checkpoint({str(path)!r}, learner, hp, {{"i": i}})
            print(i, flush=True)
            i += 1
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True,
                            cwd=Path(__file__).resolve().parents[1])
    try:
        for _ in range(3):                       # three saves done, the fourth under way
            assert proc.stdout.readline(), "writer died"
    finally:
        proc.kill()
        proc.wait()
    loaded = load_checkpoint(path)
    assert loaded.meta["i"] >= 2


def test_truncated_missing_and_foreign_files_give_clear_errors(tmp_path: Path) -> None:
    path = tmp_path / "policy.pt"
    learner = _learner("maddpg")
    save_checkpoint(path, learner, learner.hparams, {})
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="truncated or corrupt"):
        load_checkpoint(path)
    with pytest.raises(CheckpointError, match="no checkpoint at"):
        load_checkpoint(tmp_path / "nope.pt")
    path.write_bytes(b"hello")
    with pytest.raises(CheckpointError, match="truncated or corrupt"):
        load_checkpoint(path)
    torch.save({"weights": [1, 2]}, path)
    with pytest.raises(CheckpointError, match="not an acs-agents-checkpoint"):
        load_checkpoint(path)


def test_incompatible_contents_give_clear_errors(tmp_path: Path) -> None:
    path = tmp_path / "policy.pt"
    learner = _learner("maddpg")
    save_checkpoint(path, learner, learner.hparams, {})
    payload = torch.load(path, weights_only=True)
    torch.save({**payload, "version": 99}, path)
    with pytest.raises(CheckpointError, match="format version 99"):
        load_checkpoint(path)
    torch.save({**payload, "hparams": {**payload["hparams"], "colour": "red"}}, path)
    with pytest.raises(CheckpointError, match="unknown hyperparameter"):
        load_checkpoint(path)
    torch.save({**payload, "architecture": {**payload["architecture"], "obs_size": D + 1}}, path)
    with pytest.raises(CheckpointError, match="does not fit"):
        load_checkpoint(path)
    with pytest.raises(ValueError, match="JSON"):
        save_checkpoint(path, learner, learner.hparams, {"when": object()})


def test_check_compatible_names_the_mismatch() -> None:
    meta = meta_from_info(_info())
    check_compatible(meta, _info())
    with pytest.raises(CheckpointError, match="observation layout"):
        check_compatible(meta, _info(extra=1))
    with pytest.raises(CheckpointError, match="speed range"):
        check_compatible(meta, _info(v_max=50.0))


SHIPPED = sorted((Path(__file__).resolve().parents[1] / "policies").glob("*/policy.pt"))


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.parent.name)
def test_shipped_checkpoints_load_and_act(path: Path) -> None:
    loaded = load_checkpoint(path)
    learner = loaded.learner
    assert learner.algo == loaded.hparams.algo and f"-{learner.algo}" in path.parent.name
    obs = np.zeros((2, learner.n_agents, learner.obs_size), np.float32)
    actions, _ = learner.act(obs, learner.initial_state(2))
    assert actions.shape == (2, learner.n_agents, 3) and np.isfinite(actions).all()
