"""A memory probe: a toy task no actor without memory can solve, and the loop that trains on it.

:class:`CueRecall` has K worlds of N agents and episodes of ``length`` steps. At an episode's
first step every agent sees a cue of its own, ``+1`` or ``-1``; from the second on the cue is
hidden (zero) and the observation only says how far into the episode it is. At every step
agent i is rewarded ``-(a_i[0] - CUE_GAIN * cue_i) ** 2`` for its speed action, so the best
answer is the cue, every time. The actions change nothing else: a feed-forward actor sees
the same observation whatever the cue at every step after the first and can do no better than
chance there, while an actor that remembers the first step can be right every time.

It speaks the frame stream as the engines do (:class:`~acs_bridge.messages.Frame`: a reset
frame starts every episode, its command not applied; an episode ends ``truncated`` at its step
limit, with its final observation, and the world is reset at the next step), so
:func:`train_on_probe` trains any learner of :mod:`agents.learn.registry` through the
trainer's own path: the :class:`~agents.learn.experience.ExperienceBuilder` rebuilds the
transitions (and a recurrent learner's stored states) from the frames, the learner's replay
samples them, and acting carries the actor state per world and zeroes it at resets, as the
training agent does (:func:`play`). :func:`evaluate_on_probe` measures the recall, the
fraction of hidden-cue steps at which the noise-free actor answers with the cue's sign
(chance: 0.5).

    python -m agents.learn.probe --algo mardpg
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from acs_bridge.engine import EngineInfo, ObservationField, StepResult
from acs_bridge.messages import Frame
from agents.learn.action_map import from_command, to_command
from agents.learn.experience import ExperienceBuilder
from agents.learn.hparams import Hyperparameters
from agents.learn.learner import Learner
from agents.learn.registry import learner_names, make_learner

CUE_GAIN = 0.6
"""The speed action that earns the full reward is ``CUE_GAIN * cue`` (inside tanh's range)."""
V_MIN, V_MAX = 10.0, 30.0
"""Speed range the speed action maps onto (m/s; only the action matters here)."""
OBSERVATION = (ObservationField("cue", 1, "sign", "the agent's cue on the first step, else 0"),
               ObservationField("first", 1, "flag", "1 on the episode's first step"),
               ObservationField("progress", 1, "1/length", "steps taken over the step limit"))
"""One agent's observation."""


class CueRecall:
    """K worlds of the cue-recall task (see the module doc); one Generator per reset."""

    def __init__(self, n_worlds: int = 16, n_agents: int = 2, length: int = 6) -> None:
        if n_worlds < 1 or n_agents < 1 or length < 2:
            raise ValueError("need n_worlds >= 1, n_agents >= 1 and length >= 2")
        self.length = length
        self.info = EngineInfo(
            engine="probe", scenario="cue-recall",
            agents=tuple(f"agent{i}" for i in range(n_agents)), n_worlds=n_worlds,
            n_radars=0, n_targets=0, dt=1.0, max_steps=length, origin=(0.0, 0.0, 0.0),
            observation=OBSERVATION, v_min=V_MIN, v_max=V_MAX)
        """What the experience builder needs to know of the worlds."""
        self.rng = np.random.default_rng(0)
        self.cue = np.zeros((n_worlds, n_agents), np.float32)
        self.step_of = np.zeros(n_worlds, np.int64)
        self.episode = np.zeros(n_worlds, np.int32)
        self.tick = 0
        self._ended = np.zeros(n_worlds, bool)

    def reset(self, seed: int) -> Frame:
        """Start every world's first episode; returns frame 0 (every world ``reset``)."""
        k = self.info.n_worlds
        self.rng = np.random.default_rng(seed)
        self.cue = self._draw(k)
        self.step_of[:] = 0
        self.episode[:] = 0
        self.tick = 0
        self._ended = np.zeros(k, bool)
        return self._frame(np.zeros(self.cue.shape, np.float32), np.zeros(k, bool),
                           np.ones(k, bool), None)

    def step(self, actions: np.ndarray) -> Frame:
        """Apply (K, N, 3) actions (as the command they map to); worlds whose episode ended
        at the last step are reset instead. Returns the next frame."""
        velocity, direction = to_command(actions, V_MIN, V_MAX)
        applied = from_command(velocity, direction, V_MIN, V_MAX)
        reset, live = self._ended, ~self._ended
        reward = np.where(live[:, None], -(applied[..., 0] - CUE_GAIN * self.cue) ** 2, 0.0)
        self.step_of[live] += 1
        self.step_of[reset] = 0
        self.episode[reset] += 1
        self.cue[reset] = self._draw(int(reset.sum()))
        self._ended = self.step_of >= self.length
        self.tick += 1
        return self._frame(reward.astype(np.float32), self._ended.copy(), reset.copy(),
                           (velocity, direction))

    def _draw(self, k: int) -> np.ndarray:
        return self.rng.choice(np.array([-1.0, 1.0], np.float32), size=(k, self.info.n_agents))

    def _frame(self, reward: np.ndarray, truncated: np.ndarray, reset: np.ndarray,
               command: tuple[np.ndarray, np.ndarray] | None) -> Frame:
        k, n = self.cue.shape
        first = (self.step_of == 0).astype(np.float32)[:, None]
        obs = np.empty((k, n, len(OBSERVATION)), np.float32)
        obs[..., 0] = self.cue * first
        obs[..., 1] = first
        obs[..., 2] = (self.step_of / self.length).astype(np.float32)[:, None]
        state = StepResult(obs=obs, reward=reward, terminated=np.zeros(k, bool),
                           truncated=truncated, episode=self.episode.copy(),
                           episode_step=self.step_of.astype(np.int32), reset=reset, uav={},
                           radar={}, target={}, events=[])
        velocity, direction = (None, None) if command is None else command
        return Frame(sim="probe", tick=self.tick, time_s=float(self.tick), state=state,
                     applied_velocity=velocity, applied_direction=direction,
                     applied_source=None if command is None else np.zeros((k, n), np.uint8),
                     seq=self.tick)


@dataclass(frozen=True)
class ProbeResult:
    """What :func:`evaluate_on_probe` measured."""

    recall: float
    """Fraction of hidden-cue steps answered with the cue's sign (noise-free actor)."""
    first_step: float
    """The same at the first step, where the cue is shown (any actor should get it)."""
    mean_reward: float
    """Mean reward per agent and step."""
    updates: int
    """Updates the learner had done."""


def _act(learner: Learner, frame: Frame, state: np.ndarray, noise_std: float,
         rng: np.random.Generator | None) -> tuple[np.ndarray, np.ndarray]:
    """The training agent's step: zero the state of reset worlds, then act."""
    state = learner.reset_state(state, frame.state.reset)
    return learner.act(np.array(frame.state.obs), state, noise_std, rng)


def evaluate_on_probe(learner: Learner, env: CueRecall, episodes: int = 256,
                      seed: int = 12345) -> ProbeResult:
    """Noise-free recall of ``learner`` over ``episodes`` episodes (rounded up to whole
    batches of K worlds), no learning."""
    frame, state = env.reset(seed), learner.initial_state(env.info.n_worlds)
    rounds = -(-episodes // env.info.n_worlds)
    recall, first, rewards = [], [], []
    for _ in range(rounds * (env.length + 1)):
        actions, state = _act(learner, frame, state, 0.0, None)
        acted = ~frame.state.truncated    # a final frame's command is not applied
        right = np.sign(actions[..., 0]) == np.sign(env.cue)
        shown = frame.state.episode_step == 0
        recall.append(right[acted & ~shown])
        first.append(right[acted & shown])
        frame = env.step(actions)
        rewards.append(frame.state.reward[~frame.state.reset])
    return ProbeResult(recall=float(np.concatenate(recall).mean()),
                       first_step=float(np.concatenate(first).mean()),
                       mean_reward=float(np.concatenate(rewards).mean()),
                       updates=learner.updates)


def play(learner: Learner, env: CueRecall, ticks: int, seed: int,
         noise: Callable[[int], float] | None = None, rng: np.random.Generator | None = None,
         learn: Callable[[ExperienceBuilder, int], None] | None = None) -> ExperienceBuilder:
    """Act ``ticks`` ticks from a reset with ``seed`` and feed every frame to a new
    :class:`~agents.learn.experience.ExperienceBuilder`, which it returns. Each tick the
    actors act on the frame (``noise(tick)``: the exploration std, drawn from ``rng``;
    None: none), the builder takes the frame, then ``learn(builder, tick)`` runs if given."""
    builder = ExperienceBuilder(learner, env.info)
    frame, state = env.reset(seed), learner.initial_state(env.info.n_worlds)
    for tick in range(ticks):
        std = 0.0 if noise is None else noise(tick)
        actions, state = _act(learner, frame, state, std, rng)
        builder.add(frame)
        if learn is not None:
            learn(builder, tick)
        frame = env.step(actions)
    return builder


def train_on_probe(hparams: Hyperparameters, ticks: int, n_worlds: int = 16, n_agents: int = 2,
                   length: int = 6, seed: int = 0) -> tuple[Learner, ProbeResult]:
    """Train ``hparams.algo``'s learner online on :class:`CueRecall` for ``ticks`` ticks
    (:func:`play`, exploration from ``hparams``' schedule) and evaluate it: once
    ``warmup_steps`` transitions are stored, ``updates_per_step`` updates run every
    ``update_every`` ticks, as in the trainer. Deterministic for a given seed."""
    env = CueRecall(n_worlds, n_agents, length)
    learner = make_learner(hparams, n_agents, env.info.obs_size)
    rng = np.random.default_rng(seed)

    def learn(builder: ExperienceBuilder, tick: int) -> None:
        if builder.transitions >= hparams.warmup_steps and tick % hparams.update_every == 0:
            for _ in range(hparams.updates_per_step):
                learner.update(builder.replay.sample(learner.samples_per_update, rng))

    play(learner, env, ticks, seed, hparams.exploration_std, rng, learn)
    return learner, evaluate_on_probe(learner, env, seed=seed + 1)


PROBE_HPARAMS = {"hidden": 32, "lstm_hidden": 16, "batch_size": 64, "buffer_size": 20_000,
                 "warmup_steps": 256, "noise_decay_steps": 1000, "seq_len": 4, "burn_in": 2,
                 "lr_actor": 3e-3, "lr_critic": 3e-3, "gamma": 0.8}
"""Hyperparameters the probe is run with (small networks, short windows; episodes of 6
steps are longer than a window with its burn-in, so stored states are used mid-episode)."""
PROBE_TICKS = 1000
"""Ticks of training (about 985 updates) that solve the probe with memory."""


def main(argv: list[str] | None = None) -> int:
    """``python -m agents.learn.probe``: train one learner on the probe, print the result."""
    p = argparse.ArgumentParser(prog="python -m agents.learn.probe", description=__doc__.split(
        "\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", choices=learner_names(), default="mardpg")
    p.add_argument("--ticks", type=int, default=PROBE_TICKS)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    torch.set_num_threads(1)   # tiny networks: threads only add contention
    hp = Hyperparameters.from_dict({**PROBE_HPARAMS, "algo": args.algo, "seed": args.seed})
    start = time.process_time()
    _, result = train_on_probe(hp, args.ticks, seed=args.seed)
    print(f"{args.algo} seed {args.seed}: recall {result.recall:.3f} (first step "
          f"{result.first_step:.3f}), mean reward {result.mean_reward:.3f}, "
          f"{result.updates} updates, {time.process_time() - start:.1f} s CPU")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
