"""Demonstrations while training: the radar-aware planner flies some worlds, the actors the rest.

With ``Hyperparameters.demo_worlds`` D > 0, the training agent (``acs-agent --train``) flies
worlds ``0 .. D-1`` of its simulation with :class:`~agents.pilots.planner.RadarAwarePlanner`
and the others with the learned actors (and their exploration noise). The trainer knows the
same D from the hyperparameters and flags those worlds' transitions as demonstrations
(:mod:`agents.learn.experience`), for the behaviour-cloning term of the actor loss
(``bc_weight``) and as replay seeding. Evaluation flies the actors alone.
"""

from __future__ import annotations

import numpy as np

from acs_bridge.engine import EngineInfo
from acs_bridge.messages import Frame
from agents.pilots.learned import LearnedPolicy
from agents.pilots.planner import RadarAwarePlanner


class DemonstrationMix:
    """The planner on the first ``demo_worlds`` worlds, ``learned`` on the others."""

    def __init__(self, learned: LearnedPolicy, info: EngineInfo, demo_worlds: int) -> None:
        if demo_worlds < 1:
            raise ValueError(f"demo_worlds must be >= 1, got {demo_worlds}")
        self.learned, self.demo_worlds = learned, demo_worlds
        self.planner = RadarAwarePlanner(info)

    def forget(self) -> None:
        """Drop the actors' states and the planner's plans (a new run began)."""
        self.learned.forget()
        self.planner.forget()

    def act_frame(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        """(K, N) speeds and (K, N, 3) ENU directions: the planner's on the demonstration
        worlds, the actors' (with their noise) elsewhere."""
        speed, direction = self.learned.act_frame(frame)
        d = min(self.demo_worlds, speed.shape[0])
        demo_speed, demo_direction = self.planner.act_frame(frame, worlds=d)
        speed, direction = np.array(speed), np.array(direction)
        speed[:d], direction[:d] = demo_speed[:d], demo_direction[:d]
        return speed.astype(np.float32), direction.astype(np.float32)
