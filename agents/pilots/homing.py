"""Terminal homing: within a radius of its nearest unfound target, a UAV flies straight at it.

Flown behind the radar shield, the learned 3-UAV policies bring their UAVs close to the last
target and then circle it a few hundred metres outside the 300 m at which a UAV finds it:
over 200 episodes in process, homing within 500 m alone turns 77 % success into 95 % for the
best-trained seed, so most of the 15-25 % of episodes that time out are such orbits
(docs/training.md, Seventh round). :class:`TerminalHoming` wraps any frame policy and
replaces the heading of each UAV within ``radius_m`` of its nearest unfound target with the
bearing to that target (level, at the policy's speed); every other UAV keeps the policy's
command. The learned
policy still decides where each UAV goes until it is that close; the radar shield, outside
the homing, still turns a homing heading that would enter a radar's range.

``Hyperparameters.homing_m`` turns it on (0: off), in training and evaluation alike, and the
trainer stores the command that was flown, as with the shield. ``homed`` and ``flown`` count
the UAV-ticks homed and all UAV-ticks, so a result can say how much of the flight it took.
"""

from __future__ import annotations

import numpy as np

from acs_bridge.messages import Frame
from agents.pilots.decisions import FramePolicy, forget_wrapped


def nearest_unfound(pos: np.ndarray, targets: np.ndarray, unfound: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Each UAV's offset to its nearest unfound target, (K, N, 2), and that distance (K, N)
    (inf, with a zero offset, where every target is found): ``pos`` (K, N, 2) and
    ``targets`` (K, T, 2) in metres, ``unfound`` (K, T) bool."""
    to_t = targets[:, None, :, :] - pos[:, :, None, :]                     # (K, N, T, 2)
    dist = np.where(unfound[:, None, :], np.linalg.norm(to_t, axis=-1), np.inf)
    if dist.shape[-1] == 0:
        return np.zeros(pos.shape), np.full(pos.shape[:2], np.inf)
    best = np.argmin(dist, axis=-1)
    offset = np.take_along_axis(to_t, best[..., None, None], axis=2)[:, :, 0]
    nearest = np.take_along_axis(dist, best[..., None], axis=-1)[..., 0]
    return np.where(np.isfinite(nearest)[..., None], offset, 0.0), nearest


class TerminalHoming:
    """``policy`` with each UAV within ``radius_m`` of an unfound target flown straight at it."""

    def __init__(self, policy: FramePolicy, radius_m: float) -> None:
        if not (np.isfinite(radius_m) and radius_m > 0):
            raise ValueError(f"a homing radius must be a positive number of metres, "
                             f"got {radius_m}")
        self.policy, self.radius_m = policy, float(radius_m)
        self.homed = 0
        """UAV-ticks whose heading the homing set."""
        self.flown = 0
        """UAV-ticks answered, homed or not."""

    def forget(self) -> None:
        """Forget the wrapped policy's state (a new run began); the counts go on."""
        forget_wrapped(self.policy)

    def act_frame(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        """(K, N) speeds and (K, N, 3) ENU directions: the policy's, with the headings of
        the UAVs near an unfound target pointed at it."""
        speed, direction = self.policy.act_frame(frame)
        state = frame.state
        offset, dist = nearest_unfound(np.asarray(state.uav["enu"][..., :2], float),
                                       np.asarray(state.target["enu"][..., :2], float),
                                       ~np.asarray(state.target["found"], bool))
        home = dist < self.radius_m
        self.homed += int(home.sum())
        self.flown += home.size
        if not home.any():
            return speed, direction
        homed = np.array(direction, float)
        homed[home] = 0.0
        homed[..., :2][home] = offset[home] / np.maximum(dist[home], 1e-9)[:, None]
        return speed, homed

    @property
    def share(self) -> float:
        """The share of UAV-ticks homed so far (0 before the first frame)."""
        return self.homed / self.flown if self.flown else 0.0
