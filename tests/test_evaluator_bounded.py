"""``acs-evaluator`` with a cap on the records it lists and every episode streamed to JSON
lines: real server, agent and evaluator processes over Zenoh."""

from __future__ import annotations

import json
from pathlib import Path

from support import DEADLINE_S, Proc

from acs_bridge.session import free_loopback_endpoint
from launch.atomic import partial_path


def test_the_report_lists_the_first_records_and_the_stream_has_every_one(
        tmp_path: Path, procs: list) -> None:
    endpoint, report, stream = free_loopback_endpoint(), tmp_path / "eval.json", \
        tmp_path / "episodes.jsonl"
    scenario = tmp_path / "short.toml"
    scenario.write_text('name = "short"\n[uav]\ncount = 3\n[episode]\nmax_steps = 15\n')
    procs.append(server := Proc("-m", "apps.server", "--listen", endpoint, "--sim", "cap",
                                "--scenario", str(scenario), "--worlds", "2",
                                "--log-level", "INFO"))
    server.wait_line("serving")
    procs.append(evaluator := Proc("-m", "apps.evaluator", "--sim", "cap", "--connect",
                                   endpoint, "--episodes", "6", "--keep-episodes", "2",
                                   "--episodes-jsonl", str(stream), "--out", str(report)))
    procs.append(Proc("-m", "apps.agent", "--sim", "cap", "--connect", endpoint,
                      "--log-level", "WARNING"))
    assert evaluator.popen.wait(timeout=DEADLINE_S) == 0, evaluator.seen
    data = json.loads(report.read_text())
    lines = [json.loads(line) for line in stream.read_text().splitlines()]
    assert not partial_path(stream).exists()
    assert data["episodes"] >= 6 and len(lines) == data["episodes"]
    assert len(data["per_episode"]) == 2
    assert data["per_episode_left_out"] == data["episodes"] - 2
    assert [{k: v for k, v in line.items() if k != "run"} for line in lines[:2]] == \
        data["per_episode"]
    assert {line["run"] for line in lines} == {r["run"] for r in data["runs"]}
    steps = [line["steps"] for line in lines]
    assert data["steps_per_episode"] == sum(steps) / len(steps)   # totals count every one
