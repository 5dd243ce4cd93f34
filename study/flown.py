"""Checkpoints flown with other flight options than they were trained with, recorded like runs.

The runs are data: ``results/flown.toml`` lists each group (the source run's group and seeds,
the shield and homing it is flown with, and why). A :class:`FlownRun` evaluates the final
checkpoint of an earlier run (``source``) with ``acs-eval --flight actor`` plus its flight
flags over the same 1000 episodes as every run; its record goes to ``results/<name>/``
(``run.json`` names the ``source`` and the ``flight`` options, for the "Flown" table of
docs/results.md). For shipping, :func:`execute_flown` also writes a copy of the checkpoint
that records those flight options (:func:`~agents.learn.checkpoint.save_checkpoint`, weights
unchanged) to ``runs/results/<name>/policy.pt``, where :func:`~study.reproduce.ship_best`
finds it like any run's checkpoint, so ``acs-agent --flight trained`` flies it as evaluated.
No training is involved, so the training budget is the source's.
"""

from __future__ import annotations

import json
import shlex
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agents.learn.checkpoint import load_checkpoint, save_checkpoint
from agents.learn.flight import LOOKAHEAD_M, FlightOptions
from study.reproduce import (
    EVAL_EPISODES,
    EVAL_WORLDS,
    POLICIES_DIR,
    RESULTS_DIR,
    RUNS_DIR,
    record_run,
    run_logged,
)

FLOWN_FILE = Path(__file__).resolve().parent.parent / "results" / "flown.toml"
"""The flown groups, in the order of the table."""
SHIELD_MARGIN_M = 250.0
"""The margin a flown run's shield keeps unless its entry says otherwise (as the ``shield``
variants were trained with)."""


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
    """The shield it is flown with (``FlightOptions.shield_version``)."""
    lookahead_m: float = LOOKAHEAD_M
    """The shield's look-ahead (``FlightOptions.shield_lookahead_m``)."""
    homing_m: float = 0.0
    """Terminal homing radius (``FlightOptions.homing_m``; 0: off)."""
    margin_m: float = SHIELD_MARGIN_M
    """The shield's margin (``FlightOptions.shield_margin_m``)."""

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
    def options(self) -> FlightOptions:
        """The flight options it is flown with (the actor's decision interval aside)."""
        return FlightOptions(shield_margin_m=self.margin_m, shield_version=self.shield_version,
                             shield_lookahead_m=self.lookahead_m, homing_m=self.homing_m)

    @property
    def flight(self) -> dict[str, float]:
        """The flight options, as recorded in ``run.json`` (those that differ from the
        defaults, the shield's version always)."""
        return self.options.to_dict()

    def eval_command(self, checkpoint: Path) -> list[str]:
        """The ``acs-eval`` command line flying ``checkpoint`` with the run's options."""
        o = self.options
        flags = ["--flight", "actor", "--shield", f"{o.shield_margin_m:g}",
                 "--shield-version", str(o.shield_version),
                 "--shield-lookahead", f"{o.shield_lookahead_m:g}"]
        if o.homing_m:
            flags += ["--homing", f"{o.homing_m:g}"]
        return ["acs-eval", str(checkpoint), *flags,
                "--episodes", str(EVAL_EPISODES), "--worlds", str(EVAL_WORLDS),
                "--out", str(RUNS_DIR / self.name / "eval.json"), "--label", self.name]


def flown_runs(path: Path = FLOWN_FILE) -> list[FlownRun]:
    """Every flown run of ``results/flown.toml``, one per group and seed, in file order."""
    with path.open("rb") as f:
        groups = tomllib.load(f)["flown"]
    return [FlownRun(g["source"], seed, g["scenario"], g["agents"], g["algo"],
                     g["shield_version"], float(g.get("shield_lookahead_m", LOOKAHEAD_M)),
                     float(g.get("homing_m", 0.0)), float(g.get("shield_margin_m",
                                                               SHIELD_MARGIN_M)))
            for g in groups for seed in g["seeds"]]


def write_flown_copy(source: Path, out: Path, run: FlownRun) -> Path:
    """Write ``source``'s checkpoint to ``out`` with the flight options ``run`` flies it
    with (its decision interval kept; weights and hyperparameters unchanged)."""
    ckpt = load_checkpoint(source)
    flight = run.options.replace(action_repeat=ckpt.flight.action_repeat)
    return save_checkpoint(out, ckpt.learner, ckpt.hparams,
                           {**ckpt.meta, "flown_from": str(source)}, flight)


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
    """Evaluate the source's checkpoint flown with the run's options, record it under
    ``results/<name>/`` and write the copy to ship; returns the evaluation.
    ``RuntimeError`` if a step fails."""
    log = RUNS_DIR / run.name / "reproduce.log"
    source = source_checkpoint(run)
    command = run.eval_command(source)
    wall_s = run_logged(command, log, f"{run.name}: acs-eval")
    write_flown_copy(source, RUNS_DIR / run.name / "policy.pt", run)
    record = results / run.name
    record.mkdir(parents=True, exist_ok=True)
    source_record = results / run.source / "run.json"
    trained_s = (json.loads(source_record.read_text()).get("train_wall_s")
                 if source_record.exists() else None)
    return record_run(record, {
        "scenario": run.scenario, "agents": run.agents, "algo": run.algo, "seed": run.seed,
        "source": run.source, "flight": run.flight, "source_train_wall_s": trained_s,
        "eval_wall_s": round(wall_s, 1),
        "eval_command": shlex.join(command)},
        RUNS_DIR / run.name / "eval.json")
