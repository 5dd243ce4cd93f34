"""Learners that ``--algo NAME`` (``acs-train``, ``acs-trainer``) and ``Hyperparameters.algo``
can name.

Every learner module exposes ``make_learner(hparams, n_agents, obs_size, device) ->
Learner`` (the :class:`~agents.learn.learner.Learner` protocol) and raises ``ValueError``
for input it cannot learn with. Modules are imported only when their learner is asked for.
Adding a learner is one module and one line in :data:`LEARNERS` (docs/training.md, Adding
a learner); nothing else names the algorithms.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import torch

    from agents.learn.hparams import Hyperparameters
    from agents.learn.learner import Learner

LEARNERS: dict[str, str] = {
    "maddpg": "agents.learn.maddpg",
    "mardpg": "agents.learn.mardpg",
}
"""Learner name (``Hyperparameters.algo``) -> module holding its ``make_learner``."""

DEFAULT_ALGO = "maddpg"
"""The learner ``acs-train`` and ``acs-trainer`` use when ``--algo`` is not given: the one
that learns the wargame in the budgets of docs/results.md."""


class UnknownLearnerError(ValueError):
    """An ``algo`` named no learner of :data:`LEARNERS`."""


def learner_names() -> list[str]:
    """The registered learner names, sorted (the choices of ``--algo``)."""
    return sorted(LEARNERS)


def check_algo(name: str) -> None:
    """Raise :class:`UnknownLearnerError`, listing the known names, unless ``name`` is one."""
    if name not in LEARNERS:
        raise UnknownLearnerError(f"unknown algo {name!r}; known: {', '.join(learner_names())}")


def make_learner(hparams: Hyperparameters, n_agents: int, obs_size: int,
                 device: str | torch.device = "cpu", observation: Any = None) -> Learner:
    """The learner ``hparams.algo`` names, freshly initialised from ``hparams.seed``;
    ``observation`` (the engine's layout) is passed on only when given, for the views of
    ``agents.learn.features`` that need it."""
    check_algo(hparams.algo)
    module = importlib.import_module(LEARNERS[hparams.algo])
    if observation is None:
        return module.make_learner(hparams, n_agents, obs_size, device)
    return module.make_learner(hparams, n_agents, obs_size, device, observation=observation)
