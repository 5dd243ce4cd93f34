"""A teacher for the trainer: what the fixed flight rules would have flown instead.

The radar shield and terminal homing (``agents.pilots.shield``, ``agents.pilots.homing``) can
fly around an actor; here they teach it instead. For every transition the trainer rebuilds,
:meth:`RuleTeacher.label` takes the frame the actors saw and the command they flew (their
action with its exploration noise) and returns what the rules would have flown from that frame
given that command, and where they would have changed it (a UAV the homing steers flies at
full speed, as the greedy policy does). The learner pulls each actor's
action toward those corrections (``Hyperparameters.teacher_*``): the actors learn to make
them themselves, on the states they really visit (DAgger's labelling), while the agent keeps
flying the actors alone, so the critics see what the actors' own headings lead to.
"""

from __future__ import annotations

import numpy as np

from acs_bridge.engine import EngineInfo
from acs_bridge.messages import Frame
from agents.pilots.decisions import FramePolicy
from agents.pilots.homing import TerminalHoming, nearest_unfound
from agents.pilots.options import shield_for

SHIELD_VERSION = 2
"""The shield that teaches (it judges the heading the UAV will really fly)."""
CHANGED_RAD = np.radians(1.0)
"""A heading turned by more than this, or a speed changed by more than 1 %, is a correction."""


class _Flown:
    """The command that was flown, as a frame policy (what the rules wrap)."""

    def __init__(self) -> None:
        self.command: tuple[np.ndarray, np.ndarray] | None = None

    def act_frame(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        """The command set before the call."""
        assert self.command is not None
        return self.command


class _FullSpeedHoming(TerminalHoming):
    """Terminal homing that also flies the homed UAVs at full speed, as the greedy rule."""

    def __init__(self, policy: FramePolicy, radius_m: float, v_max: float) -> None:
        super().__init__(policy, radius_m)
        self.v_max = v_max

    def act_frame(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        """The homed command, at ``v_max`` for the UAVs homing."""
        speed, direction = super().act_frame(frame)
        state = frame.state
        _, dist = nearest_unfound(np.asarray(state.uav["enu"][..., :2], float),
                                  np.asarray(state.target["enu"][..., :2], float),
                                  ~np.asarray(state.target["found"], bool))
        return np.where(dist < self.radius_m, self.v_max, np.asarray(speed, float)), direction


class RuleTeacher:
    """The shield (margin ``shield_m``, 0: none) around terminal homing (``homing_m``, 0:
    none; the homed UAVs at full speed), asked about commands already flown."""

    def __init__(self, info: EngineInfo, shield_m: float = 0.0, homing_m: float = 0.0) -> None:
        if not (shield_m > 0 or homing_m > 0):
            raise ValueError("a teacher needs a shield margin or a homing radius")
        self._flown = _Flown()
        rules: FramePolicy = self._flown
        if homing_m > 0:
            rules = _FullSpeedHoming(rules, homing_m, info.v_max)
        if shield_m > 0:
            rules = shield_for(rules, shield_m, SHIELD_VERSION, info)
        self._rules = rules

    def label(self, frame: Frame, speed: np.ndarray, direction: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(K, N) speeds and (K, N, 3) directions the rules fly from ``frame`` instead of the
        flown ``speed`` (K, N) and ``direction`` (K, N, 3), and the (K, N) bool mask of the
        UAVs whose command they changed."""
        speed, direction = np.asarray(speed, float), np.asarray(direction, float)
        self._flown.command = (speed, direction)
        taught_speed, taught_direction = self._rules.act_frame(frame)
        taught_speed = np.asarray(taught_speed, float)
        taught_direction = np.asarray(taught_direction, float)
        flown_xy, taught_xy = _unit(direction[..., :2]), _unit(taught_direction[..., :2])
        turned = np.einsum("kni,kni->kn", flown_xy, taught_xy) < np.cos(CHANGED_RAD)
        slowed = np.abs(taught_speed - speed) > 0.01 * np.maximum(np.abs(speed), 1e-9)
        return taught_speed, taught_direction, turned | slowed


def _unit(xy: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(xy, axis=-1, keepdims=True)
    return np.where(norm > 1e-9, xy / np.maximum(norm, 1e-9), [1.0, 0.0])
