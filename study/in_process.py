"""Fly a frame policy in process (``LocalBackend``, no Zenoh) for some episodes, summarised.

What the probes and the behaviour tests share: reset the worlds with a layout seed, answer
every frame with the policy, and summarise the first episodes to finish
(:func:`agents.evaluation.metrics.summarise`), as ``acs-eval`` does over the gateway.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from acs_bridge.local import LocalBackend
from agents.evaluation.metrics import EpisodeTracker, summarise
from agents.pilots.decisions import FramePolicy


def summary_in_process(backend: LocalBackend, policy: FramePolicy, episodes: int, seed: int,
                 finished: Callable[[int], None] | None = None) -> dict[str, Any]:
    """Summary of the first ``episodes`` episodes ``policy`` flies on ``backend`` from a
    reset with layout ``seed``; ``finished(n)``, when given, hears each frame's count of
    newly finished episodes (a progress bar's ``update``)."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    tracker = EpisodeTracker(backend.info.engine.n_targets)
    frame = backend.reset(seed=seed)
    tracker.add(frame)
    while len(tracker.records) < episodes:
        before = len(tracker.records)
        frame = backend.step(*policy.act_frame(frame))
        tracker.add(frame)
        if finished is not None and len(tracker.records) > before:
            finished(min(len(tracker.records), episodes) - before)
    return summarise(tracker.records[:episodes])
