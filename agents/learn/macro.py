"""One transition per decision: per-tick steps folded into the steps of a decision interval.

With ``FlightOptions.action_repeat`` M > 1 the acting side decides at the episode steps
that are multiples of M and holds the command in between
(:class:`~agents.pilots.decisions.HeldCommands`). :class:`MacroSteps` turns the per-tick
steps the trainer rebuilds from frames back into decisions: a decision opens on a step whose
observation ``x`` is at an episode step ``e`` with ``e % M == 0`` (its action is the command
applied on that tick), collects the rewards of the ticks it lasts, and closes on the first
step whose next observation is at a multiple of M again, or that ends the episode. The stored
transition is ``(x at the decision, action, sum of the rewards, x' where it closed,
terminated, truncated)``: the rewards are summed, not discounted, as frame skipping does in
DQN, so ``gamma`` discounts per decision. A decision seen only in part (the builder joined or
lost frames in the middle of it) is dropped.
"""

from __future__ import annotations

import numpy as np

from agents.learn.replay import Steps


class MacroSteps:
    """Open decisions of K worlds; :meth:`add` returns the ones a tick closes."""

    def __init__(self, n_worlds: int, every: int) -> None:
        if every < 1:
            raise ValueError(f"every must be >= 1, got {every}")
        self.every = every
        self.open = np.zeros(n_worlds, bool)
        """Worlds with a decision in progress."""
        self._steps: Steps | None = None   # per world: the decision's start, rewards so far

    def drop(self, worlds: np.ndarray | None = None) -> None:
        """Forget the open decisions of ``worlds`` (all when None): their steps do not follow."""
        if worlds is None:
            self.open[:] = False
        else:
            self.open[np.asarray(worlds, np.int64)] = False

    def add(self, steps: Steps, step_before: np.ndarray, step_after: np.ndarray) -> Steps:
        """Account for one tick of ``steps`` (``worlds`` are local ids); ``step_before`` and
        ``step_after`` (M,) are the episode steps of ``obs`` and ``next_obs``. Returns the
        decisions this tick closed, as :class:`Steps` (possibly of zero rows)."""
        if self._steps is None:
            self._steps = _empty_like(steps, len(self.open))
        store, worlds = self._steps, np.asarray(steps.worlds, np.int64)
        starts = np.asarray(step_before) % self.every == 0
        begin = worlds[starts]
        for name in ("obs", "state", "actions", "demo"):
            value = getattr(steps, name)
            if value is not None:
                getattr(store, name)[begin] = value[starts]
        store.rewards[begin] = 0.0
        self.open[begin] = True
        live = self.open[worlds]
        store.rewards[worlds[live]] += steps.rewards[live]
        ends = (np.asarray(step_after) % self.every == 0) | (steps.terminated > 0) | (
            steps.truncated > 0)
        close = live & ends
        rows, done = worlds[close], np.flatnonzero(close)
        self.open[rows] = False
        return Steps(worlds=rows, obs=store.obs[rows], state=store.state[rows],
                     actions=store.actions[rows], rewards=store.rewards[rows].copy(),
                     next_obs=steps.next_obs[done], next_state=steps.next_state[done],
                     terminated=steps.terminated[done], truncated=steps.truncated[done],
                     demo=None if store.demo is None else store.demo[rows])


def _empty_like(steps: Steps, n_worlds: int) -> Steps:
    """Zeroed per-world storage with the row layout of ``steps``."""
    def zeros(value: np.ndarray) -> np.ndarray:
        return np.zeros((n_worlds, *np.shape(value)[1:]), np.asarray(value).dtype)

    return Steps(worlds=np.arange(n_worlds), obs=zeros(steps.obs), state=zeros(steps.state),
                 actions=zeros(steps.actions), rewards=zeros(steps.rewards),
                 next_obs=zeros(steps.next_obs), next_state=zeros(steps.next_state),
                 terminated=zeros(steps.terminated), truncated=zeros(steps.truncated),
                 demo=None if steps.demo is None else zeros(steps.demo))
