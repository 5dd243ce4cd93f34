"""Learned policies flown alone: the runs of ``results/learned.toml`` and their goals.

Each ``[[group]]`` of the file is trained like every run of the reproduction (``acs-train``
through the gateway, :data:`~study.reproduce.TRAIN_SETTINGS` plus the group's ``sets``, its
``minutes`` (else the file's), each of its ``seeds``) and evaluated with ``acs-eval
--flight actor``: the actor's command is what flies, with no radar shield and no terminal
homing, whatever rules taught it in training. Every run is evaluated twice: over the
project's evaluation layouts (:data:`~study.reproduce.EVAL_SEED`, ``eval_episodes``) and
over layouts never used in training or tuning (:data:`~study.reproduce.UNSEEN_SEED`,
``unseen_episodes``, ``eval-unseen.json``). ``[[goal]]`` entries say what each task's
learner must reach, judged on the 3-seed means (:func:`goal_status`). ``acs-results
--learned`` runs the missing ones.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from study.reproduce import Run

LEARNED_FILE = Path(__file__).resolve().parent.parent / "results" / "learned.toml"
"""The learned-only groups and the goals."""
FLIGHT = ("--flight", "actor")
"""How every learned-only run is evaluated: the actor alone."""


@dataclass(frozen=True)
class Goal:
    """What a task's learner must reach, flown alone, as the mean of its seeds."""

    scenario: str
    agents: int
    algo: str
    success: float | None = None
    """Success rate at least this (None: not judged)."""
    steps: float | None = None
    """Steps per episode at most this."""
    arrivals: float | None = None
    """Arrivals per episode at least this."""
    beats: str = ""
    """A learner whose success rate, with the same budget, this one must exceed."""

    @property
    def task(self) -> str:
        """``wargame3``, ``spread3``, ..."""
        return f"{self.scenario}{self.agents}"


def _load(path: Path) -> dict[str, Any]:
    with path.open("rb") as f:
        return tomllib.load(f)


def learned_runs(path: Path = LEARNED_FILE) -> list[Run]:
    """Every run of the file: each group's seeds, in file order."""
    data = _load(path)
    return [Run(g["scenario"], g["agents"], g["algo"], seed,
                float(g.get("minutes", data["minutes"])),
                variant=f"alone-{g['name']}", sets=tuple(g.get("sets", ())),
                scenario_file=g.get("scenario_file", ""),
                eval_episodes=int(data["eval_episodes"]), flight=FLIGHT,
                unseen_episodes=int(data["unseen_episodes"]))
            for g in data["group"] for seed in g["seeds"]]


SEEDS_NEEDED = 3
"""Seeds a group must have run before its goal is judged."""


def group_name(group: dict[str, Any]) -> str:
    """A group's runs' common name, their ``-s<seed>`` left off (``wargame3-maddpg-alone-X``)."""
    return f"{group['scenario']}{group['agents']}-{group['algo']}-alone-{group['name']}"


def group_changes(path: Path = LEARNED_FILE) -> dict[str, str]:
    """Group name (:func:`group_name`) -> what the group changes, for the tables."""
    return {group_name(g): g["change"] for g in _load(path)["group"]}


def goals(path: Path = LEARNED_FILE) -> list[Goal]:
    """The goals of the file, in order."""
    return [Goal(**g) for g in _load(path).get("goal", [])]


def goal_status(goal: Goal, means: dict[str, float], rival: float | None = None
                ) -> tuple[bool, list[str]]:
    """Whether ``means`` (``success_rate``, ``steps_per_episode``, ``arrivals_per_episode``
    of a group's seeds) reach ``goal``, and what it misses by how much; ``rival`` is the
    success rate ``goal.beats`` names (None when that learner has no runs)."""
    missed = []
    if goal.success is not None and means["success_rate"] < goal.success:
        missed.append(f"success {means['success_rate']:.1%} < {goal.success:.0%} "
                      f"(by {goal.success - means['success_rate']:.1%})")
    if goal.steps is not None and means["steps_per_episode"] > goal.steps:
        missed.append(f"steps {means['steps_per_episode']:.1f} > {goal.steps:g} "
                      f"(by {means['steps_per_episode'] - goal.steps:.1f})")
    if goal.arrivals is not None and means["arrivals_per_episode"] < goal.arrivals:
        missed.append(f"arrivals {means['arrivals_per_episode']:.2f} < {goal.arrivals:g} "
                      f"(by {goal.arrivals - means['arrivals_per_episode']:.2f})")
    if goal.beats:
        if rival is None:
            missed.append(f"no {goal.beats} runs to compare with")
        elif means["success_rate"] <= rival:
            missed.append(f"success {means['success_rate']:.1%} does not beat "
                          f"{goal.beats}'s {rival:.1%}")
    return not missed, missed
