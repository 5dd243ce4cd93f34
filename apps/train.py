"""``acs-train``: one command that trains a policy through the gateway.

    acs-train --scenario wargame --agents 3 --worlds 16 --minutes 30
    acs-train --algo mardpg --engine mpe --scenario simple_spread:max_cycles=45 --minutes 30

Starts three processes talking over Zenoh on a free loopback endpoint: the server
(``acs-server`` with ``--worlds K``), the trainer (``acs-trainer``) and the agent
(``acs-agent --train``, acting with the trainer's published weights and exploration noise).
A progress bar (on a terminal; elsewhere, or with ``--no-bar``, a line per checkpoint) shows
episodes, mean reward, arrivals, detections and updates/s from the trainer's JSON progress
lines, which are also kept in ``OUT/progress.jsonl``; at the end it says in words what the
run did, where the checkpoint is and what to run next (``acs-eval``, ``acs-demo --policy``).
Ctrl-C (or SIGTERM) stops everything cleanly; the trainer writes its last checkpoint first.
If any child dies (the trainer included: killed, or exiting non-zero), everything is stopped and
``acs-train`` exits 1 naming it and how it ended ("the trainer was killed by SIGKILL").

Acting is paced to learning (``acs-trainer --pace``): once updates run, the agent waits for
new weights after ``publish_every * update_every / updates_per_step`` ticks on one version,
so the update-to-tick ratio of the hyperparameters holds where updates are slower than the server
(``--no-pace`` lets the agent run free; the trainer then drops the updates it cannot do).
``--set KEY=VALUE`` sets a hyperparameter or a flight option the policy trains with
(``action_repeat``, ``shield_margin_m``, ``homing_m``, ...: docs/training.md).
``--device cuda`` (or ``auto``) runs the trainer's learner on the GPU (``acs-trainer``).

``OUT`` (default ``runs/train``, where ``acs-trainer``, compose's ``train`` profile and the
``eval`` profile's ``ACS_CHECKPOINT`` default look too) receives ``policy.pt`` (and its
``policy.pt.json`` sidecar), ``command.txt`` (the exact command line), ``hparams.json`` (and
``flight.json`` when a flight option is set), and the logs of each process (``server.log``,
``trainer.log``, ``agent.log``). A new run into a folder that holds a checkpoint replaces it
(it says so at the start, and succeeds only if it writes its own): give each run its own
``--out`` to keep them all.
"""

from __future__ import annotations

import argparse
import json
import queue
import shlex
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import IO, Any

from tqdm import tqdm

from acs_bridge.wake_queue import WakeQueue
from acs_bridge.zenoh_config import add_zenoh_arguments, zenoh_options
from agents.learn.checkpoint import sidecar_path
from agents.learn.device import pick_device
from agents.learn.overrides import RunSettings, parse_sets, resolve
from agents.learn.registry import DEFAULT_ALGO, learner_names
from apps.demo import RUNS, checkpoint_name
from launch.cli import (
    add_device,
    add_out,
    command_parser,
    non_negative_int,
    positive_float,
    positive_int,
)
from launch.output import say
from launch.output_claim import run_claiming
from launch.stack import AGENT, TRAINER, ServerSpec, Stack
from launch.watch import ChildExit, first_exit

SIM = "train"
DEFAULT_OUT = RUNS / "train"
"""Default ``--out``: the folder ``acs-trainer`` and compose's profiles use too."""


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface of ``acs-train``."""
    p = command_parser("acs-train", __doc__)
    p.add_argument("--algo", choices=learner_names(), default=DEFAULT_ALGO,
                   help="learner (agents.learn.registry)")
    p.add_argument("--engine", default="acs-like",
                   help="engine of the server (acs-server --engine: acs-like, mpe, jsbsim, "
                   "bluesky)")
    p.add_argument("--scenario", default="wargame", help="built-in name or TOML file")
    p.add_argument("--agents", type=positive_int, default=3, help="UAVs per world")
    p.add_argument("--worlds", type=positive_int, default=16, help="K batched worlds")
    p.add_argument("--minutes", type=positive_float, default=30.0, help="training budget")
    p.add_argument("--updates", type=positive_int, default=None,
                   help="stop after this many updates")
    p.add_argument("--seed", type=non_negative_int, default=0,
                   help="seed of the networks, the noise and the layouts")
    add_out(p, "the run folder (OUT/policy.pt)", DEFAULT_OUT)
    p.add_argument("--resume", type=Path, default=None, help="continue from this checkpoint")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="set a hyperparameter or a flight option (repeatable)")
    p.add_argument("--publish-every", type=positive_int, default=10,
                   help="updates between publications of the actors")
    p.add_argument("--checkpoint-every", type=positive_float, default=60.0, metavar="SECONDS",
                   help="seconds between checkpoints")
    p.add_argument("--pace", action=argparse.BooleanOptionalAction, default=True,
                   help="pace the agent's acting to the updates (--no-pace: let it act as "
                   "fast as the server steps; the trainer then drops owed updates)")
    p.add_argument("--bar", action=argparse.BooleanOptionalAction, default=None,
                   help="show a progress bar (default: when stderr is a terminal; --no-bar: "
                   "a line per checkpoint instead)")
    add_device(p)   # the trainer's
    add_zenoh_arguments(p)   # given to every child process
    return p


def resolve_settings(args: argparse.Namespace) -> RunSettings:
    """The run's hyperparameters and flight options, checked before any process starts."""
    overrides = {"seed": args.seed, **parse_sets(args.set)}
    if args.resume is None:
        return resolve(args.algo, overrides)
    saved = json.loads(sidecar_path(args.resume).read_text())
    return resolve(args.algo, parse_sets(args.set), saved["hparams"], saved.get("flight"))


def trainer_arguments(args: argparse.Namespace, out: Path, settings: RunSettings) -> list[str]:
    """The ``acs-trainer`` flags of this run: every setting passed as ``--set``."""
    trainer = ["--algo", args.algo, "--out", str(out), "--publish-every",
               str(args.publish_every), "--checkpoint-every", f"{args.checkpoint_every:g}",
               "--scenario-source", args.scenario, "--minutes", f"{args.minutes:g}",
               "--pace" if args.pace else "--no-pace"]
    if args.device != "cpu":   # the default's command line stays what it was
        trainer += ["--device", args.device]
    values = {**settings.hparams.to_dict(), **settings.flight.to_dict()}
    trainer += [x for key, value in values.items()
                for x in ("--set", f"{key}={json.dumps(value)}") if key != "algo"]
    if args.updates is not None:
        trainer += ["--updates", str(args.updates)]
    if args.resume is not None:
        trainer += ["--resume", str(args.resume)]
    return trainer


def server_spec(args: argparse.Namespace) -> ServerSpec:
    """The server of this run."""
    return ServerSpec(args.scenario, args.agents, args.worlds, args.seed, engine=args.engine,
                      command_timeout_s=30)


def agent_arguments(args: argparse.Namespace) -> list[str]:
    """The training agent's flags."""
    return ["--train", "--seed", str(args.seed), "--idle-timeout", "60"]


def child_commands(args: argparse.Namespace, stack: Stack, out: Path,
                   settings: RunSettings) -> dict[str, list[str]]:
    """The command lines of the server, trainer and agent of this run on ``stack``."""
    return {"server": stack.server_command(server_spec(args)),
            "trainer": stack.client_command(TRAINER, *trainer_arguments(args, out, settings)),
            "agent": stack.client_command(AGENT, *agent_arguments(args))}


class TrainerOutput:
    """A thread copying the trainer's stdout into ``progress.jsonl`` and a queue of lines."""

    def __init__(self, stream: IO[str], path: Path) -> None:
        self.lines: WakeQueue[str | None] = WakeQueue()
        self._thread = threading.Thread(target=self._copy, args=(stream, path), daemon=True)
        self._thread.start()

    def _copy(self, stream: IO[str], path: Path) -> None:
        with path.open("a") as log:
            for text in stream:
                log.write(text)
                log.flush()
                self.lines.put(text)
        self.lines.put(None)

    def join(self, timeout_s: float = 10.0) -> None:
        """Wait until the trainer's stdout is closed and copied."""
        self._thread.join(timeout_s)


def follow(output: TrainerOutput, others: dict[str, subprocess.Popen], minutes: float,
           bar: bool) -> dict[str, Any] | None:
    """Show the trainer's progress until its stdout closes; the last progress line. Raises
    ``RuntimeError`` naming the process if one of ``others`` (name -> process) exits first."""
    total = round(minutes * 60)
    progress = tqdm(total=total, unit="s", disable=not bar, dynamic_ncols=True)
    last = None
    try:
        while True:
            if (ended := first_exit(others, timeout_s=0)) is not None:
                raise RuntimeError(f"{ended} while the trainer was training")
            try:
                text = output.lines.get(timeout=0.5)
            except queue.Empty:
                continue
            if text is None:
                return last
            if text.startswith("{"):
                last = json.loads(text)
                _show(progress, last, total)
                if not bar and last.get("event") == "checkpoint":
                    say(f"acs-train: checkpoint {last.get('path')} after "
                        f"{last.get('updates')} updates")
    finally:
        progress.close()


def _show(progress: tqdm, line: dict[str, Any], total: int) -> None:
    """Move the bar to the line's elapsed time and show its numbers (a line without them,
    such as a checkpoint's, leaves the bar as it is)."""
    if "elapsed_s" not in line:
        return
    progress.n = min(total, int(line.get("elapsed_s", 0)))
    progress.set_postfix(ep=line.get("episodes"), reward=line.get("mean_reward"),
                         arrivals=line.get("arrivals"), detected=line.get("detections"),
                         upd=line.get("updates"), upd_s=line.get("updates_per_s"),
                         refresh=True)


def run(args: argparse.Namespace, out: Path, settings: RunSettings) -> int:
    """Start the three processes, follow the trainer, stop everything; the exit status (0
    only with a checkpoint written by this run)."""
    started = time.time()
    options = zenoh_options(args)
    stack = Stack(SIM, options.argv(), zenoh_options=options)
    output: TrainerOutput | None = None
    failed = False
    logs = {name: (out / f"{name}.log").open("a") for name in ("server", "trainer", "agent")}
    try:
        with stack:
            stack.start_server(server_spec(args), stdout=logs["server"],
                               stderr=subprocess.STDOUT)
            trainer = stack.start_client("trainer", TRAINER,
                                         *trainer_arguments(args, out, settings), ready=True,
                                         stderr=logs["trainer"])
            stack.start_client("agent", AGENT, *agent_arguments(args), stdout=logs["agent"],
                               stderr=subprocess.STDOUT)
            output = TrainerOutput(trainer.stdout, out / "progress.jsonl")
            others = {n: p for n, p in stack.procs.items() if n != "trainer"}
            last = follow(output, others, args.minutes, args.bar)
            ended = ChildExit("trainer", trainer.wait(timeout=60))
            if not ended.ok:
                said = "" if last is None else f"; its last progress line: {json.dumps(last)}"
                raise RuntimeError(f"{ended}{said}")
            say(f"acs-train: finished: {summary(last)}")
    except KeyboardInterrupt:
        print("acs-train: interrupted; stopping (the trainer saves its checkpoint)",
              file=sys.stderr)
    except (RuntimeError, TimeoutError, subprocess.TimeoutExpired) as exc:
        print(f"acs-train: error: {exc} (logs in {out})", file=sys.stderr)
        failed = True
    finally:
        stack.stop(timeout_s=60)
        if output is not None:
            output.join()
        for log in logs.values():
            log.close()
    checkpoint = out / "policy.pt"
    if not checkpoint.exists() or checkpoint.stat().st_mtime < started:
        print("acs-train: no checkpoint written")
        return 1
    print(f"acs-train: checkpoint {checkpoint}")
    if not failed:
        say(next_steps(checkpoint))
    return 1 if failed else 0


def summary(last: dict[str, Any] | None) -> str:
    """The trainer's last progress line in words."""
    if last is None:
        return "the trainer printed no progress"
    words = [f"{last.get('updates', 0)} updates in {last.get('elapsed_s', 0):.0f} s"]
    if last.get("updates_per_s") is not None:
        words[0] += f" ({last['updates_per_s']:.1f}/s)"
    if last.get("episodes"):
        words.append(f"{last['episodes']} training episodes, the last ones with a mean reward "
                     f"of {last.get('mean_reward', float('nan')):.1f}, "
                     f"{last.get('arrivals', float('nan')):.2f} arrivals and "
                     f"{last.get('detections', float('nan')):.2f} UAVs detected per episode")
    return "; ".join(words)


def next_steps(checkpoint: Path) -> str:
    """What to run next with the checkpoint a run wrote."""
    demo = RUNS / f"demo-{checkpoint_name(checkpoint)}"
    return (f"next: acs-eval {checkpoint} --episodes 100     (its metrics over 100 episodes)\n"
            f"      acs-demo --policy {checkpoint}           (watch it fly: a report and a "
            f"recording in {demo}/)")


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``acs-train``."""
    args = build_parser().parse_args(argv)
    try:
        settings = resolve_settings(args)
        pick_device(args.device)   # refused before any process starts
    except (OSError, ValueError, KeyError) as exc:
        print(f"acs-train: error: {exc}", file=sys.stderr)
        return 2
    out = args.out
    raw = sys.argv[1:] if argv is None else argv
    return run_claiming("acs-train", [out], lambda: train(args, out, settings, raw))


def train(args: argparse.Namespace, out: Path, settings: RunSettings, raw: list[str]) -> int:
    """Write the run folder's records (``raw``: the command line), then train (:func:`run`);
    the exit status."""
    if args.bar is None:
        args.bar = sys.stderr.isatty()
    if (out / "policy.pt").exists() and args.resume is None:
        print(f"acs-train: {out} holds the checkpoint of an earlier run; this run replaces "
              "it (--out gives another folder, --resume continues it)", file=sys.stderr)
    out.mkdir(parents=True, exist_ok=True)
    (out / "command.txt").write_text(shlex.join(["acs-train", *raw]) + "\n")
    (out / "hparams.json").write_text(json.dumps(settings.hparams.to_dict(), indent=2) + "\n")
    if settings.flight.to_dict():
        (out / "flight.json").write_text(json.dumps(settings.flight.to_dict(), indent=2) + "\n")
    for sig in (signal.SIGINT, signal.SIGTERM):   # also when started with SIGINT ignored
        signal.signal(sig, signal.default_int_handler)
    return run(args, out, settings)


EXIT_CODES = {0: "trained; the checkpoint is in OUT",
              1: "a child failed, or no checkpoint was written (logs in OUT)",
              2: "bad flags or settings, or OUT is written by another live run"}
"""What each exit status of ``acs-train`` means."""


if __name__ == "__main__":
    sys.exit(main())
