"""The reproduction of the paper's Table 1: which runs, and running the missing ones.

Each :class:`Run` is one ``acs-train`` run followed by one ``acs-eval`` of its final
checkpoint. Its record lives in ``results/<name>/`` (tracked in git, small): the exact
commands, the trainer's ``progress.jsonl`` (learning curve) and ``eval.json`` (the evaluation,
per-episode rows dropped). Checkpoints stay in ``runs/results/<name>/`` (not tracked); the best
of each (scenario, agents, algorithm) is copied to ``policies/`` by :func:`ship_best`.
A run whose ``eval.json`` exists is never redone, so an interrupted reproduction continues
where it stopped.
"""

from __future__ import annotations

import json
import shlex
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from agents.learn.checkpoint import sidecar_path
from launch.atomic import write_bytes_atomic, write_json_atomic

RESULTS_DIR = Path("results")
"""Tracked run records: commands, learning curves, evaluations."""
RUNS_DIR = Path("runs/results")
"""Untracked checkpoints and logs of the reproduction runs."""
POLICIES_DIR = Path("policies")
"""Tracked shipped checkpoints, one per (scenario, agents, algorithm)."""

TRAIN_SETTINGS = ("--worlds", "32", "--set", "batch_size=256", "--set", "update_every=2")
"""What every reproduction run adds to ``acs-train`` (docs/training.md, First experiments:
a smaller batch and an update every second tick see ten times more experience per minute)."""
MAX_MINUTES = 30.0
"""The wall-clock limit per run (a resumed run counts with the one it continues)."""
CONTINUED = (("wargame", 3, "mardpg"), ("wargame", 4, "mardpg"))
"""Runs whose seed 0 is resumed to the 30 minutes: fast-MARDPG, whose updates cost more."""
PARTIAL = ("wargame_po", 3)
"""The task where memory should matter: the 3-UAV wargame with radars seen only
within a sensing range; MADDPG and fast-MARDPG get the full 30 minutes each (seeds 0, 1, 2)."""
EVAL_EPISODES = 1000
"""Episodes of each evaluation (1000, as the paper's Table 1)."""
EVAL_SEED = 12345
"""Layout seed of every evaluation."""
UNSEEN_SEED = 20261225
"""Layout seed of the check on layouts never used in training or tuning (``eval-unseen.json``
of the runs that ask for it): no run trains on it and no setting was chosen by it."""
EVAL_WORLDS = 32
"""Worlds of each evaluation."""


@dataclass(frozen=True)
class Run:
    """One training run of the reproduction."""

    scenario: str
    """Built-in scenario name."""
    agents: int
    """UAVs (and targets)."""
    algo: str
    """``maddpg`` or ``mardpg``."""
    seed: int
    """Seed of the trainer (networks, exploration) and the server's layouts."""
    minutes: float
    """Wall-clock training budget."""
    continues: str = ""
    """Name of the run whose final checkpoint this one resumes ("": a fresh start)."""
    variant: str = ""
    """Name of a variant of the settings (the ablation, :mod:`study.ablation`);
    "": the reproduction's settings. Part of the run's name and group."""
    sets: tuple[str, ...] = ()
    """The variant's ``--set KEY=VALUE`` items, added after :data:`TRAIN_SETTINGS`."""
    eval_episodes: int = EVAL_EPISODES
    """Episodes of the evaluation (screening rows of the ablation use fewer)."""
    scenario_file: str = ""
    """A scenario file to train on instead of the built-in ``scenario`` (the same task with
    other reward weights); the evaluation always flies the built-in one."""
    flight: tuple[str, ...] = ()
    """``acs-eval`` flight flags of the evaluations (e.g. ``--flight actor``: the actor
    alone); none: as the policy was trained."""
    unseen_episodes: int = 0
    """Episodes of the second evaluation, on :data:`UNSEEN_SEED`'s layouts (0: none)."""

    @property
    def name(self) -> str:
        """Folder name, e.g. ``wargame3-mardpg-s0`` (``...-s0-continued`` for a resumption,
        ``wargame3-maddpg-VARIANT-s0`` for a variant)."""
        base = f"{self.group}-s{self.seed}"
        return f"{base}-continued" if self.continues else base

    @property
    def group(self) -> str:
        """Runs that differ only in seed share a group, e.g. ``wargame3-mardpg``."""
        base = f"{self.scenario}{self.agents}-{self.algo}"
        return f"{base}-{self.variant}" if self.variant else base

    def train_command(self) -> list[str]:
        """The ``acs-train`` command line of this run."""
        return ["acs-train", "--algo", self.algo, "--scenario",
                self.scenario_file or self.scenario,
                "--agents", str(self.agents), "--minutes", f"{self.minutes:g}",
                "--seed", str(self.seed), *TRAIN_SETTINGS,
                *(x for item in self.sets for x in ("--set", item)),
                *(["--resume", str(RUNS_DIR / self.continues / "policy.pt")]
                  if self.continues else []),
                "--out", str(RUNS_DIR / self.name), "--no-bar"]

    def eval_command(self, unseen: bool = False) -> list[str]:
        """The ``acs-eval`` command line of this run's final checkpoint (``unseen``: on the
        layouts of :data:`UNSEEN_SEED`, into ``eval-unseen.json``)."""
        episodes, seed, report = ((self.unseen_episodes, UNSEEN_SEED, "eval-unseen.json")
                                  if unseen else (self.eval_episodes, EVAL_SEED, "eval.json"))
        return ["acs-eval", str(RUNS_DIR / self.name / "policy.pt"),
                *(["--scenario", self.scenario] if self.scenario_file else []),
                *self.flight, "--episodes", str(episodes), "--worlds", str(EVAL_WORLDS),
                *(["--seed", str(seed)] if unseen else []),
                "--out", str(RUNS_DIR / self.name / report), "--label", self.name]


def default_runs(minutes: float = 12.0, spread_minutes: float = 5.0) -> list[Run]:
    """The reproduction's matrix: wargame with 3 UAVs (3 seeds each), with 4 (1 seed each), spread;
    and the partially observed wargame (:data:`PARTIAL`, seeds 0, 1 and 2, 30 minutes each)."""
    runs = [Run("wargame", 3, algo, seed, minutes)
            for seed in (0, 1, 2) for algo in ("mardpg", "maddpg")]
    runs += [Run("wargame", 4, algo, 0, minutes) for algo in ("mardpg", "maddpg")]
    runs += [Run(*PARTIAL, algo, seed, MAX_MINUTES)
             for seed in (0, 1, 2) for algo in ("mardpg", "maddpg")]
    runs += [Run("spread", 3, algo, 0, spread_minutes) for algo in ("mardpg", "maddpg")]
    if minutes < MAX_MINUTES:   # what the full 30 minutes buy: seed 0 continued
        runs += [Run(scenario, agents, algo, 0, MAX_MINUTES - minutes,
                     continues=f"{scenario}{agents}-{algo}-s0")
                 for scenario, agents, algo in CONTINUED]
    return runs


def is_done(run: Run, results: Path = RESULTS_DIR) -> bool:
    """Whether the run's evaluation is recorded."""
    return (results / run.name / "eval.json").exists()


def _tool(command: list[str]) -> list[str]:
    """Run a console script of this environment (next to this interpreter)."""
    return [str(Path(sys.executable).with_name(command[0])), *command[1:]]


def run_logged(command: list[str], log: Path, what: str) -> float:
    """Run a console script with its output appended to ``log``; returns its wall-clock, s.

    Raises ``RuntimeError`` naming ``what`` and the log if it fails.
    """
    log.parent.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    with log.open("a") as sink:
        done = subprocess.run(_tool(command), stdout=sink, stderr=sink)
    if done.returncode != 0:
        raise RuntimeError(f"{what} failed (exit {done.returncode}); see {log}")
    return time.monotonic() - started


def record_run(folder: Path, run: dict[str, Any], report_path: Path) -> dict[str, Any]:
    """Write ``run.json`` and the evaluation (per-episode rows dropped) into ``folder``; the
    evaluation goes last, since it marks the record as complete. Returns the evaluation."""
    report = json.loads(report_path.read_text())
    report.pop("per_episode", None)
    write_json_atomic(folder / "run.json", run)
    write_json_atomic(folder / "eval.json", report)
    return report


def execute(run: Run, results: Path = RESULTS_DIR) -> dict[str, Any]:
    """Train and evaluate ``run``, record it under ``results/<name>/``; returns the
    evaluation. Raises ``RuntimeError`` if training or evaluation fails (its log says why).
    """
    out = RUNS_DIR / run.name
    log = out / "reproduce.log"
    train_wall_s = run_logged(run.train_command(), log, f"{run.name}: acs-train")
    if not (out / "policy.pt").exists():
        raise RuntimeError(f"{run.name}: acs-train wrote no checkpoint; see {log}")
    run_logged(run.eval_command(), log, f"{run.name}: acs-eval")
    record = results / run.name
    record.mkdir(parents=True, exist_ok=True)
    if run.unseen_episodes:
        run_logged(run.eval_command(unseen=True), log, f"{run.name}: acs-eval, unseen layouts")
        unseen = json.loads((out / "eval-unseen.json").read_text())
        unseen.pop("per_episode", None)
        write_json_atomic(record / "eval-unseen.json", unseen)
    write_bytes_atomic(record / "progress.jsonl", (out / "progress.jsonl").read_bytes())
    before_s = (json.loads((results / run.continues / "run.json").read_text())["train_wall_s"]
                if run.continues else 0.0)
    return record_run(record, {
        "scenario": run.scenario, "agents": run.agents, "algo": run.algo, "seed": run.seed,
        "minutes": run.minutes, "continues": run.continues, "offset_s": before_s,
        **({"variant": run.variant, "sets": list(run.sets),
            "scenario_file": run.scenario_file} if run.variant else {}),
        **({"eval_flight": list(run.flight)} if run.flight else {}),
        **({"unseen_command": shlex.join(run.eval_command(unseen=True))}
           if run.unseen_episodes else {}),
        "train_wall_s": round(before_s + train_wall_s, 1),
        "train_command": shlex.join(run.train_command()),
        "eval_command": shlex.join(run.eval_command()),
        "hparams": json.loads((out / "hparams.json").read_text()),
    }, out / "eval.json")


REFERENCES = ("greedy", "planner")
"""Scripted policies evaluated like runs: the greedy floor and the radar-aware ceiling."""


def reference_command(scenario: str, agents: int, policy: str = "greedy",
                      out: Path | None = None) -> list[str]:
    """The ``acs-demo`` command that evaluates ``policy`` (scripted, or a file ``acs-agent``
    flies) like a run, writing to ``out`` (default: ``runs/results/<task>-<policy>``)."""
    return ["acs-demo", "--policy", policy, "--scenario", scenario, "--agents", str(agents),
            "--episodes", str(EVAL_EPISODES), "--worlds", str(EVAL_WORLDS), "--seed", "12345",
            "--no-record", "--out", str(out or RUNS_DIR / f"{scenario}{agents}-{policy}")]


def execute_reference(scenario: str, agents: int, results: Path = RESULTS_DIR,
                      policy: str = "greedy") -> dict[str, Any]:
    """Evaluate scripted ``policy`` on a task and record it as ``<task>-<policy>``."""
    name = f"{scenario}{agents}-{policy}"
    command = reference_command(scenario, agents, policy)
    run_logged(command, RUNS_DIR / name / "reproduce.log", f"{policy} reference {name}")
    record = results / name
    record.mkdir(parents=True, exist_ok=True)
    return record_run(record, {"scenario": scenario, "agents": agents, "algo": policy,
                            "seed": 0, "eval_command": shlex.join(command)},
                   RUNS_DIR / name / "demo-eval.json")


def transfer_command(source: str, engine: str) -> list[str]:
    """The ``acs-eval`` command that flies run ``source``'s checkpoint on ``engine``."""
    return ["acs-eval", str(RUNS_DIR / source / "policy.pt"), "--engine", engine,
            "--clamp-speed", "--episodes", str(EVAL_EPISODES), "--worlds", "8",
            "--out", str(RUNS_DIR / f"{source}-on-{engine}" / "eval.json"),
            "--label", f"{source} on {engine}"]


def execute_transfer(source: str, engine: str = "jsbsim", results: Path = RESULTS_DIR
                     ) -> dict[str, Any]:
    """Evaluate run ``source``'s checkpoint on another engine; record ``<source>-on-<engine>``
    (its ``run.json`` names the engine and the source, for the transfer table)."""
    name = f"{source}-on-{engine}"
    command = transfer_command(source, engine)
    wall_s = run_logged(command, RUNS_DIR / name / "reproduce.log", name)
    source_run = json.loads((results / source / "run.json").read_text())
    record = results / name
    record.mkdir(parents=True, exist_ok=True)
    return record_run(record, {
        **{k: source_run[k] for k in ("scenario", "agents", "algo", "seed")},
        "engine": engine, "source": source, "eval_wall_s": round(wall_s, 1),
        "eval_command": shlex.join(command)}, RUNS_DIR / name / "eval.json")


class Shippable(Protocol):
    """What :func:`ship_best` needs of a run: a :class:`Run` or a flown copy
    (``study.flown.FlownRun``), whose checkpoint is ``runs/results/<name>/policy.pt``."""

    scenario: str
    agents: int

    @property
    def name(self) -> str:
        """Folder name under ``results/`` and ``runs/results/``."""
        ...

    @property
    def group(self) -> str:
        """Folder name under ``policies/`` of the group it competes in."""
        ...


def ship_best(runs: Sequence[Shippable], results: Path = RESULTS_DIR,
              policies: Path = POLICIES_DIR, winners_only: bool = False) -> dict[str, str]:
    """Copy the best evaluated checkpoint of every group to ``policies/<group>/``, and name
    the best group of each scenario and agent count whose evaluation flew the actor alone
    (:func:`flew_alone`) in ``policies/best.json`` (what ``acs-demo``, ``acs-agent --shipped``
    and the compose agent fly, the actor alone by default), so no checkpoint is stored
    twice.

    Best: highest success rate (every target found, no UAV detected), then most arrivals per
    episode, then fewest steps. A task's entry in ``best.json`` changes only to a group that
    beats the one it names (judged on the evaluation of that group's ``origin.json`` run).
    Returns group -> shipped run name. Groups whose checkpoints are not on this machine keep
    what ``policies/`` holds. ``winners_only`` ships only the group that would become its
    task's entry in ``best.json`` (for the ablation's and the flown groups, so that
    ``policies/`` does not fill up with the checkpoint of every variant).
    """
    def score(name: str) -> tuple[float, float, float]:
        report = json.loads((results / name / "eval.json").read_text())
        return (report.get("success_rate", 0.0), report["arrivals_per_episode"],
                -report["steps_per_episode"])

    groups: dict[str, list[Shippable]] = {}
    for run in runs:
        if is_done(run, results) and (RUNS_DIR / run.name / "policy.pt").exists():
            groups.setdefault(run.group, []).append(run)
    best_of = {group: max(members, key=lambda r: score(r.name))
               for group, members in groups.items()}
    if winners_only:
        best_of = _task_winners(best_of, score, results, policies)
    shipped: dict[str, str] = {}
    for group, best in best_of.items():
        source = RUNS_DIR / best.name / "policy.pt"
        target = policies / group / "policy.pt"
        target.parent.mkdir(parents=True, exist_ok=True)
        write_bytes_atomic(target, source.read_bytes())
        write_bytes_atomic(sidecar_path(target), sidecar_path(source).read_bytes())
        write_json_atomic(target.parent / "origin.json", {"run": best.name})
        shipped[group] = best.name
    index_path = policies / "best.json"
    index = json.loads(index_path.read_text()) if index_path.exists() else {}
    for name in shipped.values():
        if not flew_alone(results, name):
            continue   # best.json names what flies alone: the main job flies it so
        run = next(r for r in runs if r.name == name)
        task = f"{run.scenario}{run.agents}"
        current = _shipped_run(policies, index.get(task))
        if current is None or not (results / current / "eval.json").exists() \
                or score(name) > score(current):
            index[task] = run.group
    if shipped:
        write_json_atomic(index_path, dict(sorted(index.items())))
    return shipped


RULE_SETS = ("shield_margin_m=", "homing_m=")
"""``--set`` items that make a run's policy fly with fixed rules when flown as trained."""


def flew_alone(results: Path, name: str) -> bool:
    """Whether run ``name``'s evaluation flew the actor alone (no shield, no homing): its
    report says so (``policy.flight.rules``), or, for records older than that entry, the run
    was neither flown with other options nor trained with a rule it then flew with."""
    report = json.loads((results / name / "eval.json").read_text())
    if "policy" in report:
        return not report["policy"]["flight"]["rules"]
    run_path = results / name / "run.json"
    run = json.loads(run_path.read_text()) if run_path.exists() else {}
    rules = [s for s in run.get("sets", ()) if s.startswith(RULE_SETS)
             and float(s.split("=", 1)[1]) > 0]
    return not run.get("flight") and not rules


def _task_winners(best_of: dict[str, Shippable], score: Callable[[str], tuple],
                  results: Path, policies: Path) -> dict[str, Shippable]:
    """The groups of ``best_of`` (group -> its best run) whose best beats every other group
    of its task and what ``best.json`` names for the task now."""
    index_path = policies / "best.json"
    index = json.loads(index_path.read_text()) if index_path.exists() else {}
    winners: dict[str, Shippable] = {}
    for group, run in best_of.items():
        task = f"{run.scenario}{run.agents}"
        rivals = [r for g, r in best_of.items()
                  if g != group and f"{r.scenario}{r.agents}" == task]
        current = _shipped_run(policies, index.get(task))
        if current is not None and (results / current / "eval.json").exists() \
                and score(run.name) <= score(current):
            continue
        if all(score(run.name) > score(r.name) for r in rivals):
            winners[group] = run
    return winners


def _shipped_run(policies: Path, group: str | None) -> str | None:
    """The run a shipped group's checkpoint came from (its ``origin.json``), if known."""
    origin = policies / group / "origin.json" if group else None
    if origin is None or not origin.exists():
        return None
    return json.loads(origin.read_text()).get("run")
