"""Teacher distillation: the flight rules label the commands the actors flew, the replay keeps
the labels, and the actor loss pulls each actor toward the corrections."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from acs_bridge.local import LocalBackend
from agents.learn.experience import ExperienceBuilder
from agents.learn.hparams import Hyperparameters
from agents.learn.registry import make_learner
from agents.learn.replay import TransitionBatch
from agents.pilots.teacher import RuleTeacher
from sim_server.config import load_scenario
from sim_server.engine import AcsEngine


def backend(worlds: int = 4) -> LocalBackend:
    return LocalBackend(AcsEngine(load_scenario("wargame", agents=3), n_worlds=worlds))


def toward(frame, what: str) -> np.ndarray:
    """(K, N, 3) directions from each UAV to the first ``what`` (radar or target) entity."""
    state = frame.state
    offset = np.asarray(getattr(state, what)["enu"][:, :1, :2], float) - \
        np.asarray(state.uav["enu"][..., :2], float)
    direction = np.zeros(np.shape(state.uav["enu"]))
    direction[..., :2] = offset / np.linalg.norm(offset, axis=-1, keepdims=True)
    return direction


def test_the_shield_corrects_a_heading_into_a_radar_and_leaves_one_away_from_it() -> None:
    with backend() as b:
        frame = b.reset(seed=3)
        speed = np.full((4, 3), 30.0)
        into = toward(frame, "radar")
        teacher = RuleTeacher(b.info.engine, shield_m=250.0)
        _, _, changed = teacher.label(frame, speed, into)
        near = np.linalg.norm(np.asarray(frame.state.radar["enu"][:, :1, :2]) -
                              np.asarray(frame.state.uav["enu"][..., :2]), axis=-1)
        close = near < np.asarray(frame.state.radar["range_m"])[:, :1] + 250.0 + 900.0
        assert changed[close].all(), "every UAV flying at a radar within the look-ahead"
        away = -into
        _, kept, changed_away = teacher.label(frame, speed, away)
        assert not changed_away.all()
        assert np.allclose(kept[~changed_away][..., :2], away[~changed_away][..., :2])


def test_homing_labels_a_straight_line_to_the_nearest_unfound_target() -> None:
    with backend() as b:
        frame = b.reset(seed=5)
        speed = np.full((4, 3), 25.0)
        east = np.zeros((4, 3, 3))
        east[..., 0] = 1.0
        teacher = RuleTeacher(b.info.engine, homing_m=1e6)    # every UAV is within reach
        taught_speed, direction, changed = teacher.label(frame, speed, east)
        assert np.allclose(np.linalg.norm(direction[..., :2], axis=-1), 1.0)
        assert np.all(taught_speed == b.info.engine.v_max) and changed.all()   # full speed
        with pytest.raises(ValueError, match="shield margin or a homing radius"):
            RuleTeacher(b.info.engine)


def fly_at_radars(hp: Hyperparameters, ticks: int) -> ExperienceBuilder:
    """A builder with a shield teacher that saw 2 worlds fly at their radars for ``ticks``."""
    with backend(2) as b:
        info = b.info.engine
        learner = make_learner(hp, info.n_agents, info.obs_size)
        builder = ExperienceBuilder(learner, info, teacher=RuleTeacher(info, 250.0))
        frame = b.reset(seed=3)
        builder.add(frame)
        for _ in range(ticks):
            frame = b.step(np.full((2, 3), 30.0), toward(frame, "radar"))
            builder.add(frame)
    return builder


def test_the_builder_stores_the_labels_and_counts_the_corrections() -> None:
    builder = fly_at_radars(Hyperparameters(hidden=8, buffer_size=64, teacher_shield_m=250.0),
                            3)
    replay = builder.replay
    assert len(replay) == 6 and builder.labelled == 18
    assert builder.corrected == int(replay.teacher_mask[:6].sum()) > 0
    corrected = replay.teacher_mask[:6] > 0
    assert not np.allclose(replay.teacher[:6][corrected], replay.actions[:6][corrected])


def test_the_actor_moves_toward_the_teachers_actions_where_it_corrected() -> None:
    hp = Hyperparameters(hidden=16, teacher_shield_m=250.0, teacher_weight=10.0,
                         lr_actor=0.01)
    learner = make_learner(hp, 2, 4)
    rng = np.random.default_rng(0)
    b = 64
    obs = rng.normal(size=(b, 2, 4)).astype(np.float32)
    target = np.zeros((b, 2, 3), np.float32)
    target[..., 0], target[..., 1] = 0.5, 1.0       # fly at 0.5 due east, every sample
    mask = np.ones((b, 2), np.float32)
    batch = TransitionBatch(obs, rng.uniform(-1, 1, (b, 2, 3)).astype(np.float32),
                            np.zeros((b, 2), np.float32), obs, np.zeros(b, np.float32),
                            np.zeros(b, np.float32), teacher=target, teacher_mask=mask)

    def distance() -> float:
        with torch.no_grad():
            acts, _ = learner.act(obs, learner.initial_state(b))
        unit = acts[..., 1:] / np.linalg.norm(acts[..., 1:], axis=-1, keepdims=True)
        return float(np.abs(unit - target[..., 1:]).mean() + np.abs(acts[..., 0] - 0.5).mean())

    before = distance()
    for _ in range(60):
        learner.update(batch)
    assert distance() < 0.5 * before
    off = Hyperparameters(hidden=16, teacher_weight=10.0)   # no rule: the term is off
    assert not off.teaches and Hyperparameters(teacher_homing_m=1.0).teaches


def test_teacher_options_are_checked_and_left_out_until_set() -> None:
    assert "teacher_weight" not in Hyperparameters().to_dict()
    assert Hyperparameters(teacher_shield_m=250.0).to_dict()["teacher_shield_m"] == 250.0
    for bad in ({"teacher_shield_m": -1.0}, {"teacher_homing_m": float("nan")},
                {"teacher_shield_m": 250.0, "demo_worlds": 2, "bc_weight": 1.0}):
        with pytest.raises(ValueError):
            Hyperparameters.from_dict(bad)


def test_fast_mardpg_keeps_the_labels_in_its_windows_and_learns_from_them() -> None:
    hp = Hyperparameters(algo="mardpg", hidden=8, lstm_hidden=8, buffer_size=256, seq_len=2,
                         burn_in=1, batch_size=8, teacher_shield_m=250.0)
    builder = fly_at_radars(hp, 6)
    learner, replay = builder.learner, builder.replay
    assert replay.teacher_mask.sum() == builder.corrected > 0
    batch = replay.sample(16, np.random.default_rng(0))
    assert batch.teacher.shape == (*batch.actions.shape,)
    assert batch.teacher_mask.shape == batch.rewards.shape
    assert np.all(batch.teacher_mask[~batch.valid] == 0)
    losses = learner.update(batch)
    assert np.isfinite(losses["actor_loss"])
