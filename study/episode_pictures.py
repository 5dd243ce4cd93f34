"""Top-down pictures of a few evaluation episodes: radar discs, targets and UAV tracks.

    python -m study.episode_pictures                   # docs/figures/episodes-wargame3.png
    python -m study.episode_pictures --out PATH --episodes 3   # default 6

Flies the first ``--episodes`` evaluation layouts of the 3-UAV wargame with three policies:
the radar-aware planner, the best learner (the group ``policies/best.json`` names for
``wargame3``, its actor alone, as ``acs-agent`` flies it by default:
:func:`agents.pilots.options.with_options`) and the Table-1 policy
(``policies/wargame3-maddpg``; one row when it is the best learner). The layouts are those
of the 1000-episode evaluations (``acs-eval``: :data:`~study.reproduce.EVAL_WORLDS`
worlds, layout seed :data:`EVAL_SEED`): episode ``i`` of the picture is the first episode
of world ``i``, so all three policies fly the same ones, and, the worlds being stepped
together as there, with the same commands the evaluation sent.

The policies fly a server started for the purpose (``acs-server`` as a child process in
lockstep, on a free loopback endpoint), through the gateway like every agent: ``agents``
never imports the engine. :func:`record_tracks` takes any backend with the client's surface
(:class:`~acs_bridge.pettingzoo_env.Backend`), so an in-process
:class:`~acs_bridge.local.LocalBackend` flies the same episodes in tests.

Each episode's record (:class:`EpisodeTrack`) holds every UAV's ENU track, the radars and
their ranges, the targets and which were found, where each UAV was detected and when each
target was found; its outcome is the evaluator's
(:class:`~agents.evaluation.metrics.EpisodeTracker`).
:func:`~study.episode_drawing.plot_episodes` draws a grid (rows: policies, columns:
episodes) as a PNG, written atomically. Exit status: 0 with the picture written; 1 when
flying failed; 2 for bad flags or a missing or unusable checkpoint (as ``acs-eval``).
"""

from __future__ import annotations

import argparse
import contextlib
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from acs_bridge.client import Client, GatewayError
from acs_bridge.engine import EngineInfo
from acs_bridge.events import EventKind
from acs_bridge.messages import Frame
from acs_bridge.pettingzoo_env import Backend
from agents.evaluation.metrics import EpisodeTracker
from agents.learn.checkpoint import CheckpointError
from agents.learn.flight import FlightOptions
from agents.pilots.decisions import FramePolicy
from agents.pilots.learned import LearnedPolicy
from agents.pilots.options import with_options
from agents.pilots.planner import RadarAwarePlanner
from agents.pilots.shipped import best_group
from launch.atomic import write_bytes_atomic
from launch.cli import add_out, command_parser, non_negative_int, positive_int
from launch.stack import ServerSpec, Stack
from launch.watch import ChildFailedError
from study.episode_drawing import outcome_text, plot_episodes
from study.episode_tracks import EpisodeTrack, Sighting
from study.reproduce import EVAL_WORLDS, POLICIES_DIR
from study.results_doc import ALGO_NAMES, episodes_figure

SCENARIO, AGENTS = "wargame", 3
"""The task pictured: the 3-UAV wargame."""
TASK = f"{SCENARIO}{AGENTS}"
"""Its name in ``policies/best.json``."""
EVAL_SEED = 12345
"""Layout seed of every evaluation (``acs-eval --seed``, the scripted references too)."""
DEFAULT_OUT = Path("docs/figures") / episodes_figure(SCENARIO, AGENTS)
"""Where the picture goes by default (``docs/results.md`` shows it)."""
OLD_GROUP = "wargame3-maddpg"
"""The Table-1 policy: MADDPG trained and flown without the shield."""
SIM = "pictures"
"""Simulation id of the server flown."""

def start_track(frame: Frame, world: int) -> EpisodeTrack:
    """The record of ``world``'s episode that ``frame`` (a reset frame) starts."""
    s = frame.state
    return EpisodeTrack(world=world, radars=np.array(s.radar["enu"][world]),
                        ranges=np.array(s.radar["range_m"][world], float),
                        targets=np.array(s.target["enu"][world]),
                        tracks=[np.array(s.uav["enu"][world])],
                        found=np.array(s.target["found"][world], bool))


def add_step(track: EpisodeTrack, frame: Frame, agents: tuple[str, ...]) -> None:
    """Add ``frame``'s step of the track's world: positions, found flags, events."""
    s, step = frame.state, track.steps + 1
    track.tracks.append(np.array(s.uav["enu"][track.world]))
    track.found = np.array(s.target["found"][track.world], bool)
    for event in s.events:
        if event["world"] != track.world:
            continue
        if event["kind"] == EventKind.DETECTION:
            track.detections.append(Sighting(step, agents.index(event["uav"]), event["radar"]))
        elif event["kind"] == EventKind.ARRIVAL:
            track.arrivals.append(Sighting(step, agents.index(event["uav"]), event["target"]))


def record_tracks(backend: Backend, policy: FramePolicy, episodes: int,
                 seed: int = EVAL_SEED, max_steps: int | None = None) -> list[EpisodeTrack]:
    """Reset ``backend`` with ``seed`` and fly ``policy`` until worlds 0..``episodes``-1 have
    each finished their first episode (or ``max_steps`` steps, which leaves the unfinished
    ones without an outcome); returns their records, by world."""
    info = backend.info.engine
    if not 1 <= episodes <= info.n_worlds:
        raise ValueError(f"{episodes} episodes need as many worlds; the server has "
                         f"{info.n_worlds}")
    frame = backend.reset(seed)
    tracker = EpisodeTracker(info.n_targets)
    tracker.add(frame)
    open_tracks = {w: start_track(frame, w) for w in range(episodes)}
    done: dict[int, EpisodeTrack] = {}
    while open_tracks and (max_steps is None or frame.tick < max_steps):
        frame = backend.step(*policy.act_frame(frame))
        for track in open_tracks.values():
            add_step(track, frame, info.agents)
        for record in tracker.add(frame):
            if record.world in open_tracks:
                done[record.world] = open_tracks.pop(record.world)
                done[record.world].outcome = record
    done.update(open_tracks)
    return [done[w] for w in range(episodes)]


def policy_for(spec: str, info: EngineInfo) -> tuple[FramePolicy, str]:
    """``planner`` or a checkpoint path as ``acs-agent`` flies it by default (deterministic;
    a checkpoint's actor alone, with its decision interval), and how it flies, in words.
    Raises ``CheckpointError``."""
    if spec == "planner":
        return RadarAwarePlanner(info), "scripted, knows the layout"
    learned = LearnedPolicy.from_checkpoint(spec, info)
    algo = learned.learner.hparams.algo
    alone = FlightOptions(action_repeat=learned.flight.action_repeat)
    return (with_options(learned, info, train=False, flight=alone),
            f"{ALGO_NAMES.get(algo, algo)}, {alone.describe()}")


def default_rows(policies: Path) -> list[tuple[str, str]]:
    """(row title, policy spec) of the picture: the planner, the best learner and the
    Table-1 policy from ``policies``; ``FileNotFoundError`` names a missing checkpoint."""
    best = best_group(TASK, policies)
    if best is None:
        raise FileNotFoundError(f"{policies / 'best.json'} names no policy for {TASK}")
    rows = [("radar-aware planner", "planner")]
    learners = [(f"best learner: {best}", best), (f"Table-1 policy: {OLD_GROUP}", OLD_GROUP)]
    for title, group in learners if best != OLD_GROUP else learners[1:]:
        checkpoint = policies / group / "policy.pt"
        if not checkpoint.exists():
            raise FileNotFoundError(f"no checkpoint {checkpoint}")
        rows.append((title, str(checkpoint)))
    return rows


@contextlib.contextmanager
def served(worlds: int, seed: int = EVAL_SEED) -> Iterator[Client]:
    """A lockstep client of a ``wargame`` server of ``worlds`` worlds started for the block
    (a child process on a free loopback endpoint), stopped afterwards."""
    with Stack(SIM) as stack:
        stack.start_server(ServerSpec(SCENARIO, AGENTS, worlds, seed, command_timeout_s=60))
        with Client(sim=SIM, connect=stack.endpoint, agent="pictures", timeout_s=60.0) as client:
            yield client


def fly_rows(specs: list[tuple[str, str]], episodes: int, worlds: int = EVAL_WORLDS,
             seed: int = EVAL_SEED, max_steps: int | None = None
             ) -> list[tuple[str, list[EpisodeTrack]]]:
    """Fly every (title, policy spec) on the same layouts of one server; (label, records),
    the label saying how the policy flies."""
    rows = []
    with served(worlds, seed) as client:
        for title, spec in specs:
            policy, how = policy_for(spec, client.info.engine)
            rows.append((f"{title}\n({how})",
                         record_tracks(client, policy, episodes, seed, max_steps)))
    return rows


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface."""
    p = command_parser("python -m study.episode_pictures", __doc__)
    add_out(p, "the PNG", DEFAULT_OUT)
    p.add_argument("--episodes", type=positive_int, default=6, help="evaluation layouts (columns)")
    p.add_argument("--policies", type=Path, default=POLICIES_DIR,
                   help="folder of the shipped policies and best.json")
    p.add_argument("--worlds", type=positive_int, default=EVAL_WORLDS,
                   help="worlds stepped together (the evaluation's, for its very episodes)")
    p.add_argument("--seed", type=non_negative_int, default=EVAL_SEED, help="layout seed")
    p.add_argument("--max-steps", type=positive_int, default=None,
                   help="stop after this many steps (unfinished episodes are marked cut)")
    return p


def summary_lines(rows: list[tuple[str, list[EpisodeTrack]]]) -> list[str]:
    """One line per pictured episode: policy, layout and outcome."""
    lines = []
    for label, tracks in rows:
        name = label.replace("\n", " ")
        lines += [f"{name}, layout {i + 1} (world {t.world}): {', '.join(outcome_text(t))}"
                  for i, t in enumerate(tracks)]
    return lines


def main(argv: list[str] | None = None) -> int:
    """Entry point: fly the episodes, write the picture, print the outcomes."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.episodes < 1 or args.worlds < args.episodes:
        parser.error("--episodes must be at least 1 and at most --worlds")
    if args.max_steps is not None and args.max_steps < 1:
        parser.error("--max-steps must be at least 1")
    import torch

    torch.set_num_threads(1)   # as acs-agent: the same arithmetic, the same tracks
    try:
        specs = default_rows(args.policies)
        rows = fly_rows(specs, args.episodes, args.worlds, args.seed, args.max_steps)
    except (FileNotFoundError, CheckpointError) as exc:
        print(f"episode_pictures: error: {exc}", file=sys.stderr)
        return 2
    except (GatewayError, ChildFailedError, TimeoutError, subprocess.SubprocessError) as exc:
        print(f"episode_pictures: error: flying failed: {exc}", file=sys.stderr)
        return 1
    png = plot_episodes(rows, title=f"{SCENARIO}, {AGENTS} UAVs: the first {args.episodes} "
                        f"evaluation layouts (seed {args.seed}), seen from above")
    write_bytes_atomic(args.out, png)
    for line in summary_lines(rows):
        print(line)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
