"""Which torch device a learner runs on, from a ``--device`` choice (``launch.cli.DEVICES``).

A learner keeps everything of its own on one device (:attr:`ActorCriticLearner.device
<agents.learn.base.ActorCriticLearner.device>`): its networks, their optimiser states, every
batch it is handed (moved there when its update starts) and the update's tensors. Its replay
buffer stays in host memory, sampled with the trainer's ``np.random.Generator``, so the same
seed draws the same batches whatever the device.
"""

from __future__ import annotations

import torch

from launch.cli import DEVICES


def pick_device(choice: str) -> torch.device:
    """``auto``: CUDA where torch sees a CUDA device, else the CPU; ``cpu`` and ``cuda`` as
    named. ``ValueError`` for ``cuda`` without a CUDA device, or an unknown choice."""
    if choice not in DEVICES:
        raise ValueError(f"unknown device {choice!r}; choose one of {', '.join(DEVICES)}")
    if choice == "auto":
        choice = "cuda" if torch.cuda.is_available() else "cpu"
    if choice == "cuda" and not torch.cuda.is_available():
        raise ValueError("--device cuda: torch sees no CUDA device here (torch "
                         f"{torch.__version__}); use --device cpu or auto")
    return torch.device(choice)
