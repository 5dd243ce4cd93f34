"""The TorchRL peers, trained and evaluated like the reproduction's runs.

Each :class:`PeerRun` is one ``python -m study.peers.torchrl_train`` run (TorchRL's own MAPPO
or MADDPG on our PettingZoo env, :mod:`study.peers`) followed by the same evaluation as every
scripted reference: ``acs-demo`` flying the exported actor over 1000 episodes (32 worlds,
layout seed 12345). Its record goes to ``results/<name>/`` as for the other runs; the actor
stays in ``runs/results/<name>/actor.ts``. Needs the ``peers`` extra
(``pip install -e '.[peers]'``).
"""

from __future__ import annotations

import importlib.util
import json
import shlex
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from launch.atomic import write_bytes_atomic
from study.reproduce import (
    MAX_MINUTES,
    RESULTS_DIR,
    RUNS_DIR,
    record_run,
    reference_command,
    run_logged,
)

LIBRARY = "torchrl"
"""The peer library (``run.json``'s ``library``)."""
PEER_ALGOS = ("mappo", "maddpg")
"""TorchRL algorithms trained on the task."""
ACTOR_FILE = "actor.ts"
"""The exported actor the evaluation flies (:mod:`agents.pilots.external`)."""


@dataclass(frozen=True)
class PeerRun:
    """One peer training run and its evaluation."""

    algo: str
    """``mappo`` or ``maddpg`` (TorchRL's)."""
    seed: int
    """Seed of torch, the env and the layouts during training."""
    minutes: float = MAX_MINUTES
    """Wall-clock training budget: 30 minutes, as our full runs."""
    scenario: str = "wargame"
    agents: int = 3

    @property
    def name(self) -> str:
        """Folder name, e.g. ``wargame3-torchrl-mappo-s0``."""
        return f"{self.scenario}{self.agents}-{LIBRARY}-{self.algo}-s{self.seed}"

    @property
    def out(self) -> Path:
        """Where the trainer writes its actor and progress."""
        return RUNS_DIR / self.name

    def train_command(self) -> list[str]:
        """The training command line."""
        return ["python", "-m", "study.peers.torchrl_train", "--algo", self.algo,
                "--minutes", f"{self.minutes:g}", "--seed", str(self.seed),
                "--scenario", self.scenario, "--agents", str(self.agents),
                "--out", str(self.out)]

    def eval_command(self) -> list[str]:
        """The ``acs-demo`` command that evaluates the exported actor like a reference."""
        return reference_command(self.scenario, self.agents, str(self.out / ACTOR_FILE),
                                 out=self.out)


def peer_runs(seeds: tuple[int, ...] = (0,)) -> list[PeerRun]:
    """Every peer algorithm on the 3-UAV wargame, one run per seed."""
    return [PeerRun(algo, seed) for seed in seeds for algo in PEER_ALGOS]


def peers_installed() -> bool:
    """Whether the ``peers`` extra (TorchRL) is importable here."""
    return importlib.util.find_spec("torchrl") is not None


def execute_peer(run: PeerRun, results: Path = RESULTS_DIR) -> dict[str, Any]:
    """Train and evaluate ``run``, record it under ``results/<name>/``; returns the
    evaluation. Raises ``RuntimeError`` if training or evaluation fails (its log says why)."""
    log = run.out / "reproduce.log"
    train_wall_s = run_logged(run.train_command(), log, f"{run.name}: training")
    if not (run.out / ACTOR_FILE).exists():
        raise RuntimeError(f"{run.name}: the trainer wrote no {ACTOR_FILE}; see {log}")
    run_logged(run.eval_command(), log, f"{run.name}: evaluation")
    record = results / run.name
    record.mkdir(parents=True, exist_ok=True)
    progress = run.out / "progress.jsonl"
    if progress.exists():
        write_bytes_atomic(record / "progress.jsonl", progress.read_bytes())
    settings = run.out / "settings.json"
    return record_run(record, {
        "scenario": run.scenario, "agents": run.agents, "algo": f"{LIBRARY}-{run.algo}",
        "library": LIBRARY, "seed": run.seed, "minutes": run.minutes,
        "train_wall_s": round(train_wall_s, 1),
        "train_command": shlex.join(run.train_command()),
        "eval_command": shlex.join(run.eval_command()),
        **({"settings": json.loads(settings.read_text())} if settings.exists() else {}),
    }, run.out / "demo-eval.json")
