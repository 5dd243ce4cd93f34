"""A stalled subscriber cannot stall the simulation, and never loses data silently.

Observers follow the lossy ``monitor`` key and refill gaps from the server's history
(docs/protocol.md, section 8.1). With an observer SIGSTOPped, lockstep keeps its pace; after
SIGCONT the observer has every frame, or reports exactly the ones the history no longer held.
The 20 s measurement, with the rates side by side, is ``python -m bench.stall_bench``;
these use 3 s and tell a stall from pace.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from support import DEADLINE_S, Proc

from acs_bridge.session import free_loopback_endpoint
from bench.stall_bench import run_kind

pytestmark = pytest.mark.e2e

STOP_S = 3.0
SMALL_SOCKET_BUFFERS = ("--zenoh-cfg", "transport/link/tcp/so_rcvbuf:16384",
                        "--zenoh-cfg", "transport/link/tcp/so_sndbuf:16384")
"""Kernel socket buffers of a few frames, on the server and the observer: with the default,
auto-tuned ones the kernel holds every frame of a short stop, and then neither a stall nor a
loss shows within 3 s."""
STALL_RATIO = 0.25
"""Below this share of its running rate, lockstep stalled. A subscriber of a lossless key gives
about 0.03 here; a drop-allowed observer about 1 (0.5 on a machine loaded 6x over its cores).
How close to full pace it stays is a speed figure for ``bench.stall_bench`` (goal 0.9), not
asserted here: this tells a stall from pace, with room for a noisy machine."""


def stopped(kind: str, folder: Path, warm_s: float = 2.0,
            server_args: tuple[str, ...] = ()) -> dict:
    """``bench.stall_bench.run_kind`` with small socket buffers on both ends."""
    return run_kind(kind, warm_s=warm_s, stop_s=STOP_S, folder=folder,
                    server_args=(*server_args, *SMALL_SOCKET_BUFFERS),
                    observer_args=SMALL_SOCKET_BUFFERS)


def test_a_stopped_observer_keeps_pace_and_recovers_every_frame(tmp_path: Path) -> None:
    result = stopped("observer", tmp_path)
    said = json.dumps(result)            # whole: pytest shortens a dict in its message
    assert result["ratio"] >= STALL_RATIO, said
    assert result["exact"] and result["missing"] == 0 and result["lost_frames"] == 0, said
    assert result["frames"] == result["published"], said


def test_a_stopped_subscriber_of_a_lossless_key_stalls_lockstep(tmp_path: Path) -> None:
    """What the check above tells apart: the protocol-1 listener does stall the server."""
    result = stopped("frame-key", tmp_path)
    assert result["ratio"] < STALL_RATIO, result


def test_what_the_history_no_longer_holds_is_reported_exactly(tmp_path: Path) -> None:
    result = stopped("observer", tmp_path, warm_s=1.0, server_args=("--history-frames", "100"))
    said = json.dumps(result)
    assert result["ratio"] >= STALL_RATIO, said
    assert result["lost_frames"] > 0 and result["exact"], said  # got + lost = published
    assert result["frames"] + result["lost_frames"] == result["published"], said


def test_episode_0_is_evaluated_when_frame_0_came_before_the_evaluator(
        tmp_path: Path, procs: list[Proc]) -> None:
    endpoint, report = free_loopback_endpoint(), tmp_path / "eval.json"
    scenario = tmp_path / "short.toml"
    scenario.write_text('name = "short"\n[uav]\ncount = 3\n[episode]\nmax_steps = 20\n')
    procs.append(server := Proc("-m", "apps.server", "--listen", endpoint, "--sim", "e0",
                                "--scenario", str(scenario), "--worlds", "2",
                                "--log-level", "INFO"))
    server.wait_line("serving")          # frame 0 is out: nobody was listening
    procs.append(evaluator := Proc("-m", "apps.evaluator", "--sim", "e0", "--connect",
                                   endpoint, "--episodes", "2", "--out", str(report)))
    procs.append(agent := Proc("-m", "apps.agent", "--sim", "e0", "--connect",
                               endpoint, "--log-level", "WARNING"))
    assert evaluator.popen.wait(timeout=DEADLINE_S) == 0, evaluator.seen
    agent.kill()
    episodes = json.loads(report.read_text())["per_episode"]
    assert sorted((e["world"], e["episode"]) for e in episodes) == [(0, 0), (1, 0)]
