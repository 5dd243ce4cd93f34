"""Transitions rebuilt from the lossless frame stream, into the learner's replay buffer.

A frame of tick t carries, per world, the state after the step and the command that was
applied to reach it (``applied_velocity``/``applied_direction``), so a trainer needs nothing
but frames. For every world not ``reset`` at t, one transition is stored:

    (obs[t-1], from_command(applied[t]), reward[t], obs[t], terminated[t], truncated[t])

A world reset at t (a new episode; its command was not applied) gives none. A gap (frames
missed, a server reset, a new run of a restarted server, or the first frame seen) gives none
for that frame and ends every world's episode in the replay (``break_episode``), since its
next step does not follow the last one stored. A frame follows the previous one when both
are of the same run, its tick is one more, and so is its ``seq`` (where frames have one).

Each transition also carries the actor states before and after the step (the learner's
:class:`~agents.learn.learner.Learner` state: empty for feed-forward learners, LSTM states
for fast-MARDPG), and the learner's replay keeps what it needs (``add_steps``). Frames do
not carry the agent's states, so the builder recomputes them by letting the learner's own
actors observe the stream (``Learner.observe``, zeroed where ``reset``), with the current
weights; the stored states are therefore as stale as the weights that made them, which the
burn-in of :mod:`agents.learn.replay` refreshes.

Three options change what is stored: with the hyperparameter ``demo_worlds`` D the
transitions of this simulation's worlds ``0 .. D-1`` (flown by the radar-aware planner,
:mod:`agents.pilots.demonstrations`) are flagged ``demo``; with a ``teacher`` (a
:class:`Teacher`, e.g. :class:`agents.pilots.teacher.RuleTeacher`) every transition also
carries the action the teacher would have flown from the same frame instead of the one that
was flown, and where it would have changed it; with the flight option ``action_repeat`` M > 1
the per-tick steps are folded into one transition per decision (:mod:`agents.learn.macro`).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from acs_bridge.engine import EngineInfo
from acs_bridge.messages import Frame
from agents.learn.action_map import from_command
from agents.learn.learner import Learner, Replay
from agents.learn.macro import MacroSteps
from agents.learn.replay import Steps


class Teacher(Protocol):
    """What a teacher is asked for each frame (see :mod:`agents.pilots.teacher`)."""

    def label(self, frame: Frame, speed: np.ndarray, direction: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(K, N) speeds, (K, N, 3) directions flown instead from ``frame``, and the (K, N)
        bool mask of the commands it changed."""
        ...


def _follows(prev: Frame, frame: Frame) -> bool:
    """Whether ``frame`` is the step right after ``prev`` (same run, next tick and seq)."""
    if frame.run != prev.run or frame.tick != prev.tick + 1:
        return False
    return frame.seq is None or prev.seq is None or frame.seq == prev.seq + 1


class ExperienceBuilder:
    """Feeds frames of one simulation in; fills :attr:`replay` with the transitions they imply.

    Several builders (one per simulation) may share one ``replay`` (the learner's
    ``make_replay`` for all their worlds): each then owns the worlds ``world_offset ..
    world_offset + n_worlds - 1``, so transitions of different (sim, world) pairs never mix.
    """

    def __init__(self, learner: Learner, info: EngineInfo, replay: Replay | None = None,
                 world_offset: int = 0, action_repeat: int = 1,
                 teacher: Teacher | None = None) -> None:
        self.learner, self.info = learner, info
        self.replay = replay if replay is not None else learner.make_replay(info.n_worlds)
        self.world_offset = world_offset
        self.prev: Frame | None = None
        self.gaps = 0
        """Tick gaps seen (the first frame not counted)."""
        self.transitions = 0
        """Transitions stored so far (one per world and step; per decision with
        ``action_repeat`` > 1)."""
        self._state_in = learner.initial_state(info.n_worlds)   # before seeing prev obs
        self._state_out = self._state_in.copy()                 # after seeing prev obs
        hp = learner.hparams
        self.demo_worlds = min(hp.demo_worlds, info.n_worlds)
        """Worlds ``0 .. demo_worlds - 1`` are flown by the demonstrator."""
        self.macro = MacroSteps(info.n_worlds, action_repeat) if action_repeat > 1 else None
        """Folds ticks into decisions when ``action_repeat`` > 1."""
        if teacher is not None and self.macro is not None:
            raise ValueError("a teacher labels single ticks: it cannot be combined with "
                             "action_repeat > 1")
        self.teacher = teacher
        """Labels every transition with what it would have flown (None: no teacher)."""
        self.corrected = 0
        """UAV-steps stored whose command the teacher would have changed."""
        self.labelled = 0
        """UAV-steps stored with a teacher's label."""

    def add(self, frame: Frame) -> int:
        """Account for one frame; return the number of transitions it gave."""
        prev, self.prev = self.prev, frame
        follows = prev is not None and _follows(prev, frame)
        if prev is not None and not follows:
            self.gaps += 1
        if not follows or frame.applied_velocity is None:
            self._break_all()
            added = 0
        else:
            added = self._store(prev, frame)
        self._advance_state(frame, follows)
        self.transitions += added
        return added

    def _break_all(self) -> None:
        if self.macro is not None:
            self.macro.drop()
        for world in range(self.info.n_worlds):
            self.replay.break_episode(self.world_offset + world)

    def _store(self, prev: Frame, frame: Frame) -> int:
        s = frame.state
        live = np.flatnonzero(~np.asarray(s.reset, bool))
        if live.size == 0:
            return 0
        actions = from_command(frame.applied_velocity[live], frame.applied_direction[live],
                               self.info.v_min, self.info.v_max)
        teacher = mask = None
        if self.teacher is not None:
            teacher, mask = self._labels(prev, frame, live)
        steps = Steps(
            worlds=live, obs=prev.state.obs[live],
            state=self._state_in[live], actions=actions, rewards=s.reward[live],
            next_obs=s.obs[live], next_state=self._state_out[live],
            terminated=s.terminated[live].astype(np.float32),
            truncated=s.truncated[live].astype(np.float32),
            demo=(live < self.demo_worlds).astype(np.float32) if self.demo_worlds else None,
            teacher=teacher, teacher_mask=mask)
        if self.macro is not None:
            steps = self.macro.add(steps, prev.state.episode_step[live],
                                   s.episode_step[live])
            if len(steps.worlds) == 0:
                return 0
        steps.worlds = steps.worlds + self.world_offset
        self.replay.add_steps(steps)
        return len(steps.worlds)

    def _labels(self, prev: Frame, frame: Frame, live: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
        """The teacher's canonical actions (M, N, A) from ``prev`` given the flown command,
        and the (M, N) mask of its corrections, for the ``live`` worlds."""
        assert self.teacher is not None
        speed, direction, changed = self.teacher.label(prev, frame.applied_velocity,
                                                        frame.applied_direction)
        actions = from_command(np.asarray(speed)[live], np.asarray(direction)[live],
                               self.info.v_min, self.info.v_max)
        mask = np.asarray(changed, bool)[live]
        self.corrected += int(mask.sum())
        self.labelled += mask.size
        return actions, mask.astype(np.float32)

    def _advance_state(self, frame: Frame, follows: bool) -> None:
        """States before and after the actors see ``frame.state.obs``."""
        start = self._state_out if follows else self.learner.initial_state(self.info.n_worlds)
        self._state_in = self.learner.reset_state(start, frame.state.reset)
        self._state_out = self.learner.observe(np.array(frame.state.obs), self._state_in)
