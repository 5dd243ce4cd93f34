"""Issue 13, part 2: the ablation of what makes a learned policy avoid the radars.

Every row is a :class:`~study.reproduce.Run` of MADDPG with the reproduction's
settings (:data:`~study.reproduce.TRAIN_SETTINGS`) plus the ``--set`` items of one
:class:`Variant`, trained on the same wall-clock budget; ``acs-results --ablation`` runs and
records the missing ones (``results/<scenario><N>-maddpg-<variant>-s<seed>/``), and
:func:`ablation_section` renders their table. Variant records are kept out of the Table-1
sections; the full runs compete with Table 1's for shipping
(:func:`~study.reproduce.ship_best`: the best success rate of each task is flown by
the main job).
"""

from __future__ import annotations

from dataclasses import dataclass

from study.reproduce import EVAL_EPISODES, Run


@dataclass(frozen=True)
class Variant:
    """One row of the ablation: a name, what it changes, and its ``--set`` items."""

    name: str
    """Part of the run name (``wargame3-maddpg-NAME-s0``)."""
    change: str
    """What differs from the reproduction's settings, for the table."""
    sets: tuple[str, ...] = ()
    """``KEY=VALUE`` hyperparameter overrides (``acs-train --set``)."""
    scenario_file: str = ""
    """A scenario file with other reward weights to train on ("": the built-in one)."""


NO_DISTANCE = "study/scenarios/wargame-no-distance.toml"
"""The wargame with the per-step distance term made negligible (``distance_scale_m`` 1e7)
and the progress term kept at 10 per km (``progress_weight`` 1e5): the reward then prices a
detection step at 3 steps of progress instead of a fraction of the distance term."""

ROUTE = "study/scenarios/wargame-route.toml"
"""The wargame with the distance and progress terms measured along radar-free routes
(``[reward] route_distance``, ``sim_server/route_field.py``) instead of the straight line."""

AVOID = "study/scenarios/wargame-avoid.toml"
"""Radar avoidance made local: the no-distance reward, a detection penalty of 5 and a
``proximity_penalty`` of 5 within 500 m beyond each radar's range."""

VARIANTS = (
    Variant("base", "none: the reproduction's settings (batch 256, an update every 2 ticks)"),
    Variant("repeat4", "a decision every 4 ticks (`action_repeat=4`)", ("action_repeat=4",)),
    Variant("demo4-bc1", "4 of 32 worlds flown by the planner + behaviour cloning, weight 1",
            ("demo_worlds=4", "bc_weight=1.0")),
    Variant("demo8-bc10", "8 of 32 planner worlds + behaviour cloning, weight 10",
            ("demo_worlds=8", "bc_weight=10.0")),
    Variant("nodist", "reward without the distance term (`wargame-no-distance.toml`)",
            scenario_file=NO_DISTANCE),
    Variant("nodist-repeat4", "nodist + a decision every 4 ticks", ("action_repeat=4",),
            NO_DISTANCE),
    Variant("nodist-demo8-bc10", "nodist + demo8-bc10", ("demo_worlds=8", "bc_weight=10.0"),
            NO_DISTANCE),
    Variant("route", "distance and progress measured along radar-free routes "
            "(`wargame-route.toml`)", scenario_file=ROUTE),
    Variant("avoid", "nodist, a detection step costs 5, radars repel from 500 m beyond their "
            "range (`wargame-avoid.toml`)", scenario_file=AVOID),
    Variant("shield", "headings shielded from the radars' range + 250 m "
            "(`shield_margin_m=250`, agents/pilots/shield.py)",
            ("shield_margin_m=250", "shield_version=1")),
    Variant("shield2", "shield version 2: also judges the heading flown this tick, and a "
            "path may reach a target near a radar (`shield_version=2`)",
            ("shield_margin_m=250", "shield_version=2")),
    Variant("shield2-gamma99", "shield2 + discount 0.99 (a horizon of ~100 s, not ~20 s)",
            ("shield_margin_m=250", "shield_version=2", "gamma=0.99")),
    Variant("shield2-repeat4", "shield2 + a decision every 4 ticks (`action_repeat=4`)",
            ("shield_margin_m=250", "shield_version=2", "action_repeat=4")),
    Variant("shield2-home1000", "shield2 + terminal homing: within 1 km of its nearest unfound "
            "target a UAV flies straight at it (`homing_m=1000`, agents/pilots/homing.py)",
            ("shield_margin_m=250", "shield_version=2", "homing_m=1000")),
    Variant("shield2-home1500", "shield2 + terminal homing within 1.5 km (`homing_m=1500`)",
            ("shield_margin_m=250", "shield_version=2", "homing_m=1500")),
)
"""The screening rows, in the order of the table."""

FULL = ("demo4-bc1", "route", "avoid", "shield", "shield2", "shield2-gamma99", "shield2-repeat4",
        "shield2-home1000", "shield2-home1500")
"""The variants trained on the full budget with 3 seeds: ``demo4-bc1`` had the most arrivals
in the first screening; ``route``, ``avoid`` and ``shield`` came after it (docs/training.md,
Fifth round), ``shield2`` and its two longer horizons after those (Sixth round), and
``shield2-home1000`` and (for 4 UAVs, whose UAVs are farther from their targets)
``shield2-home1500`` after the orbits found in the Seventh."""

SCREEN_MINUTES = 6.0
"""Budget of each screening row."""
SCREEN_EPISODES = 200
"""Evaluation episodes of each screening row."""
FULL_MINUTES = 30.0
"""Budget of each full run (the issue's limit)."""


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
