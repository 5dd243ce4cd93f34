"""A decision interval: the policy's command chosen every M episode steps and held between.

:class:`HeldCommands` wraps any frame policy (learned, scripted, or the training mix of
:mod:`agents.pilots.demonstrations`): on a frame whose world is at an episode step that is
a multiple of ``every`` (0 included, so every episode starts with a decision) it sends the
wrapped policy's command for that world, and otherwise the command it sent last. The
trainer folds the ticks back into one transition per decision (:mod:`agents.learn.macro`),
so the learner sees an M times shorter episode. ``Hyperparameters.action_repeat`` sets
``every``; the agent applies it to training and evaluation alike. The wrapped policy is still
asked on every frame (its answer is dropped between decisions), which keeps it simple and
costs a forward pass per tick.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from acs_bridge.messages import Frame


class FramePolicy(Protocol):
    """Anything that answers a frame with speeds and directions."""

    def act_frame(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        """(K, N) speeds and (K, N, 3) ENU directions answering ``frame``."""
        ...


def forget_wrapped(policy: FramePolicy) -> None:
    """Tell ``policy`` that a new run began, if it keeps state (has ``forget``)."""
    forget = getattr(policy, "forget", None)
    if forget is not None:
        forget()


class HeldCommands:
    """``policy``'s command at decision steps (every ``every`` episode steps), held between."""

    def __init__(self, policy: FramePolicy, every: int) -> None:
        if every < 1:
            raise ValueError(f"a decision interval must be >= 1 step, got {every}")
        self.policy, self.every = policy, every
        self.held: tuple[np.ndarray, np.ndarray] | None = None
        """The commands sent last, (K, N) speeds and (K, N, 3) directions."""

    def forget(self) -> None:
        """Drop the held commands and the wrapped policy's state (a new run began)."""
        self.held = None
        forget_wrapped(self.policy)

    def decisions(self, frame: Frame) -> np.ndarray:
        """(K,) bool: the worlds that choose a new command on ``frame``."""
        state = frame.state
        decide = (np.asarray(state.episode_step) % self.every == 0) | np.asarray(state.reset)
        if self.held is None or self.held[0].shape[0] != decide.shape[0]:
            decide[:] = True
        return decide

    def act_frame(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        """(K, N) speeds and (K, N, 3) ENU directions: new where a world decides, else held."""
        decide = self.decisions(frame)
        speed, direction = self.policy.act_frame(frame)
        if self.held is not None and not decide.all():
            speed = np.where(decide[:, None], speed, self.held[0])
            direction = np.where(decide[:, None, None], direction, self.held[1])
        self.held = (np.array(speed), np.array(direction))
        return speed, direction
