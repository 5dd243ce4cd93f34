"""Checkpoints flown with other flight options than they were trained with, recorded like runs.

A :class:`FlownRun` takes the final checkpoint of an earlier run (``source``), writes a copy
whose hyperparameters carry the radar shield (and terminal homing, ``homing_m``) it is to be
flown with (weights unchanged:
``python -m study.shield_probe --save``), and evaluates the copy with ``acs-eval`` over the
same 1000 episodes as every run. Its record goes to ``results/<name>/`` (``run.json`` names
the ``source`` and the ``flight`` options, for the "Flown" table of docs/results.md); the copy
stays in ``runs/results/<name>/policy.pt``, where :func:`~study.reproduce.ship_best`
finds it like any run's checkpoint. No training is involved, so the training budget is the
source's.
"""

from __future__ import annotations

import json
import shlex
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agents.pilots.shield import LOOKAHEAD_M
from study.reproduce import (
    EVAL_EPISODES,
    EVAL_WORLDS,
    POLICIES_DIR,
    RESULTS_DIR,
    RUNS_DIR,
    record_run,
    run_logged,
)

SHIELD_MARGIN_M = 250.0
"""The margin every flown run's shield keeps (as the ``shield`` variants were trained with)."""
SHORT_LOOKAHEAD_M = 450.0
"""The shorter look-ahead tried (the best of 300-1300 m in an in-process probe of 200
episodes: docs/training.md, Sixth round)."""

HOMING_RADII_M = (500.0, 1000.0)
"""The terminal homing radii flown on trained checkpoints: 500 m (the UAV must bring itself
within 200 m of the sensing range) and 1 km."""
WIDE_HOMING_M = 2000.0
"""The widest homing radius flown, on the 4-UAV Table-1 policy only."""
FOUR_UAV_HOMING_M = 1500.0
"""The homing radius the 4-UAV runs trained with 1 km of it are flown with (in process, 200
episodes, seed 0: 82 % success at 1 km, 96.5 % at 1.5 km, 98.5 % at 2 km)."""


@dataclass(frozen=True)
class FlownRun:
    """One earlier run's checkpoint flown behind radar shield ``shield_version``."""

    source_group: str
    """Group of the source run, e.g. ``wargame3-maddpg-shield-full``."""
    seed: int
    """The source run's seed."""
    scenario: str
    agents: int
    algo: str
    shield_version: int
    """The shield it is flown with (``Hyperparameters.shield_version``)."""
    lookahead_m: float = LOOKAHEAD_M
    """The shield's look-ahead (``Hyperparameters.shield_lookahead_m``)."""
    homing_m: float = 0.0
    """Terminal homing radius (``Hyperparameters.homing_m``; 0: off)."""

    @property
    def source(self) -> str:
        """The run whose checkpoint is flown."""
        return f"{self.source_group}-s{self.seed}"

    @property
    def group(self) -> str:
        """Flown runs that differ only in the source's seed share a group."""
        look = "" if self.lookahead_m == LOOKAHEAD_M else f"-look{self.lookahead_m:g}"
        home = f"-home{self.homing_m:g}" if self.homing_m else ""
        return f"{self.source_group}-shield{self.shield_version}{look}{home}-flown"

    @property
    def name(self) -> str:
        """Folder name, e.g. ``wargame3-maddpg-shield-full-shield2-flown-s0``."""
        return f"{self.group}-s{self.seed}"

    @property
    def flight(self) -> dict[str, float]:
        """The flight options it adds to the source's hyperparameters."""
        flight = {"shield_margin_m": SHIELD_MARGIN_M, "shield_version": self.shield_version}
        if self.lookahead_m != LOOKAHEAD_M:
            flight["shield_lookahead_m"] = self.lookahead_m
        if self.homing_m:
            flight["homing_m"] = self.homing_m
        return flight

    def save_command(self, checkpoint: Path) -> list[str]:
        """The command that writes the shielded copy of ``checkpoint``."""
        return ["python", "-m", "study.shield_probe", str(checkpoint),
                "--save", str(RUNS_DIR / self.name / "policy.pt"),
                "--margins", f"{SHIELD_MARGIN_M:g}", "--shield-version", str(self.shield_version),
                *(["--lookahead", f"{self.lookahead_m:g}"] if self.lookahead_m != LOOKAHEAD_M
                  else []),
                *(["--homing", f"{self.homing_m:g}"] if self.homing_m else [])]

    def eval_command(self) -> list[str]:
        """The ``acs-eval`` command line of the shielded copy."""
        return ["acs-eval", str(RUNS_DIR / self.name / "policy.pt"),
                "--episodes", str(EVAL_EPISODES), "--worlds", str(EVAL_WORLDS),
                "--json", str(RUNS_DIR / self.name / "eval.json"), "--label", self.name]


def flown_runs() -> list[FlownRun]:
    """The flown rows: the 3-UAV Table-1 MADDPG policy (trained without a shield) behind
    shield version 1; version 2 on the 3-UAV runs trained with version 1 (seeds 0-2) and on
    the Table-1 MADDPG policies of both tasks; version 2 with the shorter look-ahead on the
    3-UAV Table-1 policy and on the runs trained with version 2 (seeds 0-2); and with
    terminal homing: each radius of :data:`HOMING_RADII_M` on the 3-UAV runs trained with
    version 2 (seeds 0-2), 1 km on the 3-UAV Table-1 policy, 1 and 2 km on the 4-UAV Table-1
    policy, 1 km on the 4-UAV run trained with version 2, and 1.5 km on the 4-UAV runs
    trained with version 2 and 1 km of homing (seeds 0-2)."""
    runs = [FlownRun("wargame3-maddpg", 2, "wargame", 3, "maddpg", 1)]   # the first shield
    runs += [FlownRun("wargame3-maddpg-shield-full", seed, "wargame", 3, "maddpg", 2)
             for seed in (0, 1, 2)]
    runs.append(FlownRun("wargame3-maddpg", 2, "wargame", 3, "maddpg", 2))
    runs.append(FlownRun("wargame4-maddpg", 0, "wargame", 4, "maddpg", 2))
    runs.append(FlownRun("wargame3-maddpg", 2, "wargame", 3, "maddpg", 2, SHORT_LOOKAHEAD_M))
    runs += [FlownRun("wargame3-maddpg-shield2-full", seed, "wargame", 3, "maddpg", 2,
                      SHORT_LOOKAHEAD_M) for seed in (0, 1, 2)]
    for radius in HOMING_RADII_M:   # + terminal homing (Seventh round)
        runs += [FlownRun("wargame3-maddpg-shield2-full", seed, "wargame", 3, "maddpg", 2,
                          SHORT_LOOKAHEAD_M, radius) for seed in (0, 1, 2)]
    runs.append(FlownRun("wargame3-maddpg", 2, "wargame", 3, "maddpg", 2, SHORT_LOOKAHEAD_M,
                         HOMING_RADII_M[1]))
    runs += [FlownRun("wargame4-maddpg", 0, "wargame", 4, "maddpg", 2, homing_m=radius)
             for radius in (*HOMING_RADII_M[1:], WIDE_HOMING_M)]
    runs.append(FlownRun("wargame4-maddpg-shield2-full", 0, "wargame", 4, "maddpg", 2,
                         homing_m=HOMING_RADII_M[1]))
    runs += [FlownRun("wargame4-maddpg-shield2-home1000-full", seed, "wargame", 4, "maddpg", 2,
                      homing_m=FOUR_UAV_HOMING_M) for seed in (0, 1, 2)]
    return runs


def source_checkpoint(run: FlownRun, policies: Path = POLICIES_DIR) -> Path:
    """The source run's final checkpoint: ``runs/results/<source>/policy.pt``, else the
    shipped checkpoint whose ``origin.json`` names the source; ``RuntimeError`` if neither
    is on this machine (retrain the source first: ``acs-results --only SOURCE``)."""
    own = RUNS_DIR / run.source / "policy.pt"
    if own.exists():
        return own
    for origin in sorted(policies.glob("*/origin.json")):
        if json.loads(origin.read_text()).get("run") == run.source:
            return origin.parent / "policy.pt"
    raise RuntimeError(f"{run.name}: no checkpoint of {run.source} here (neither {own} nor a "
                       f"shipped policy from it); train it first")


def execute_flown(run: FlownRun, results: Path = RESULTS_DIR) -> dict[str, Any]:
    """Write the shielded copy of the source's checkpoint, evaluate it, and record it under
    ``results/<name>/``; returns the evaluation. ``RuntimeError`` if a step fails."""
    log = RUNS_DIR / run.name / "reproduce.log"
    save = run.save_command(source_checkpoint(run))
    run_logged(save, log, f"{run.name}: shielded copy")
    wall_s = run_logged(run.eval_command(), log, f"{run.name}: acs-eval")
    record = results / run.name
    record.mkdir(parents=True, exist_ok=True)
    source_record = results / run.source / "run.json"
    trained_s = (json.loads(source_record.read_text()).get("train_wall_s")
                 if source_record.exists() else None)
    return record_run(record, {
        "scenario": run.scenario, "agents": run.agents, "algo": run.algo, "seed": run.seed,
        "source": run.source, "flight": run.flight, "source_train_wall_s": trained_s,
        "eval_wall_s": round(wall_s, 1),
        "eval_command": f"{shlex.join(save)} && {shlex.join(run.eval_command())}"},
        RUNS_DIR / run.name / "eval.json")
