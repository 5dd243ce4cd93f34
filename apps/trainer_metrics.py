"""The metrics ``acs-trainer --metrics`` serves: one per progress-line figure."""

from __future__ import annotations

from acs_bridge.metrics import Metrics

TRAINER_SERIES = (
    ("acs_trainer_updates_total", "updates", "counter", "Learner updates."),
    ("acs_trainer_updates_per_second", "updates_per_s", "gauge",
     "Updates per second since the last progress line."),
    ("acs_trainer_replay_size", "buffer", "gauge", "Transitions in the replay buffer."),
    ("acs_trainer_transitions_total", "transitions", "counter", "Transitions stored."),
    ("acs_trainer_episodes_total", "episodes", "counter", "Training episodes ended."),
    ("acs_trainer_dropped_updates_total", "dropped_updates", "counter",
     "Owed updates dropped because the learner fell behind."),
    ("acs_trainer_weights_version", "weights_version", "gauge", "Actor weights published."),
    ("acs_trainer_lost_frames_total", "lost_frames", "counter", "Frames never recovered."),
)
"""(metric, progress-line key, kind, help) of every trainer metric."""


def trainer_metrics() -> Metrics:
    """The trainer's metrics, declared (set from each progress line)."""
    metrics = Metrics()
    for name, _, kind, text in TRAINER_SERIES:
        metrics.describe(name, kind, text)
    return metrics
