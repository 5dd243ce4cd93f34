"""The ablation of what makes a learned policy avoid the radars, read from
``results/ablation.toml``.

Every row is a :class:`~study.reproduce.Run` of MADDPG with the reproduction's settings
(:data:`~study.reproduce.TRAIN_SETTINGS`) plus the ``sets`` of one :class:`Variant` (each a
``KEY=VALUE`` of ``acs-train --set``: a hyperparameter or a flight option), trained on the
same wall-clock budget; ``acs-results --ablation`` runs and records the missing ones
(``results/<scenario><N>-maddpg-<variant>-s<seed>/``), and :func:`ablation_section` renders
their table. Variant records are kept out of the Table-1 sections; the full runs compete with
Table 1's for shipping (:func:`~study.reproduce.ship_best`: the best success rate of each task
is flown by the main job). The rows, their budgets and which are trained in full are data,
in the TOML file; nothing here lists them.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

from study.reproduce import EVAL_EPISODES, Run


@dataclass(frozen=True)
class Variant:
    """One row of the ablation: a name, what it changes, and its ``--set`` items."""

    name: str
    """Part of the run name (``wargame3-maddpg-NAME-s0``)."""
    change: str
    """What differs from the reproduction's settings, for the table."""
    sets: tuple[str, ...] = ()
    """``KEY=VALUE`` overrides of hyperparameters or flight options (``acs-train --set``)."""
    scenario_file: str = ""
    """A scenario file with other reward weights to train on ("": the built-in one)."""


ABLATION_FILE = Path(__file__).resolve().parent.parent / "results" / "ablation.toml"
"""The ablation's rows, budgets and full runs."""


def _load(path: Path = ABLATION_FILE) -> dict:
    with path.open("rb") as f:
        data = tomllib.load(f)
    return data


_DATA = _load()
VARIANTS = tuple(Variant(v["name"], v["change"], tuple(v.get("sets", ())),
                         v.get("scenario_file", "")) for v in _DATA["variant"])
"""The screening rows, in the order of the table."""
FULL = tuple(_DATA["full"])
"""The variants trained on the full budget with 3 seeds (why each: the file's comments)."""
SCREEN_MINUTES = float(_DATA["screen_minutes"])
"""Budget of each screening row."""
SCREEN_EPISODES = int(_DATA["screen_episodes"])
"""Evaluation episodes of each screening row."""
FULL_MINUTES = float(_DATA["full_minutes"])
"""Budget of each full run."""


def variant(name: str) -> Variant:
    """The variant called ``name``; ``KeyError`` listing the known ones."""
    for v in VARIANTS:
        if v.name == name:
            return v
    raise KeyError(f"no variant {name!r}; known: {[v.name for v in VARIANTS]}")


def _run(v: Variant, agents: int, seed: int, minutes: float, full: bool) -> Run:
    return Run("wargame", agents, "maddpg", seed, minutes,
               variant=f"{v.name}-full" if full else v.name, sets=v.sets,
               scenario_file=v.scenario_file,
               eval_episodes=EVAL_EPISODES if full else SCREEN_EPISODES)


def ablation_runs(minutes: float = SCREEN_MINUTES, full_minutes: float = FULL_MINUTES
                  ) -> list[Run]:
    """Every screening row on wargame with 3 UAVs (seed 0, ``minutes`` each, 200 evaluation
    episodes); then, on ``full_minutes`` with 1000 evaluation episodes, each variant of
    :data:`FULL` with seeds 0-2 and the base with seed 0 on 3 UAVs, and each of :data:`FULL`
    with seeds 0-2 on 4 UAVs (``...-<variant>-full-s<seed>``)."""
    runs = [_run(v, 3, 0, minutes, False) for v in VARIANTS]
    for name in FULL:
        runs += [_run(variant(name), 3, seed, full_minutes, True) for seed in (0, 1, 2)]
    runs.append(_run(variant("base"), 3, 0, full_minutes, True))
    for name in FULL:
        runs += [_run(variant(name), 4, seed, full_minutes, True) for seed in (0, 1, 2)]
    return runs
