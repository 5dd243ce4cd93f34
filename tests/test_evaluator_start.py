"""An evaluator counts the episodes that end after it starts, not those the history still holds.

Real server, agent and evaluators over Zenoh: a first evaluator reports three episodes; a
second one started after it, on the same still-flying simulation, must report three other
episodes (it once finished at once with the first one's list, flown before it started);
``--from-history`` counts the old ones too.
"""

from __future__ import annotations

import json
from pathlib import Path

from support import DEADLINE_S, Proc

from launch.procs import Child, module

SIM = "fresh"


def _evaluate(endpoint: str, out: Path, procs: list, *extra: str) -> dict:
    """Run an evaluator for 3 episodes to its end; its report."""
    procs.append(evaluator := Proc("-m", "apps.evaluator", "--sim", SIM, "--connect", endpoint,
                                   "--episodes", "3", "--out", str(out), *extra))
    assert evaluator.popen.wait(timeout=DEADLINE_S) == 0, evaluator.seen
    return json.loads(out.read_text())


def _episodes(report: dict) -> list[int]:
    return sorted(e["episode"] for e in report["per_episode"])


def test_a_later_evaluator_counts_only_episodes_that_end_after_it_starts(
        endpoint: str, tmp_path: Path, procs: list) -> None:
    scenario = tmp_path / "short.toml"
    scenario.write_text('name = "short"\n[uav]\ncount = 3\n[episode]\nmax_steps = 20\n')
    procs.append(server := Proc("-m", "apps.server", "--listen", endpoint, "--sim", SIM,
                                "--scenario", str(scenario), "--history-frames", "65536",
                                "--log-level", "INFO"))
    server.wait_line("serving")
    first = tmp_path / "first.json"
    procs.append(evaluator := Child(module("apps.evaluator", "--sim", SIM, "--connect",
                                           endpoint, "--episodes", "3", "--out", str(first)),
                                    stream="stdout"))
    evaluator.wait_line("evaluator: listening")   # the agent flies only once it listens
    procs.append(Proc("-m", "apps.agent", "--sim", SIM, "--connect", endpoint,
                      "--log-level", "WARNING"))
    assert evaluator.popen.wait(timeout=DEADLINE_S) == 0, evaluator.seen
    before = json.loads(first.read_text())
    assert _episodes(before) == [0, 1, 2]

    later = _evaluate(endpoint, tmp_path / "later.json", procs)
    assert later["episodes"] == 3
    assert min(_episodes(later)) > max(_episodes(before)), (_episodes(later), before)
    assert before["ended_before_start"] == 0 and later["ended_before_start"] >= 3

    history = _evaluate(endpoint, tmp_path / "history.json", procs, "--from-history")
    assert _episodes(history) == [0, 1, 2] and history["ended_before_start"] == 0
