"""``acs-train``: one command that trains a policy through the gateway.

    acs-train --algo mardpg --scenario wargame --agents 3 --worlds 16 --minutes 30
    acs-train --engine mpe --scenario simple_spread:max_cycles=45 --minutes 30

Starts three processes talking over Zenoh on a free loopback endpoint: the server
(``acs-server`` with ``--worlds K``), the trainer (``acs-trainer``) and the agent
(``acs-agent --train``, acting with the trainer's published weights and exploration noise).
A progress bar shows episodes, mean reward, arrivals, detections and updates/s from the
trainer's JSON progress lines, which are also kept in ``OUT/progress.jsonl``. Ctrl-C (or
SIGTERM) stops everything cleanly; the trainer writes its last checkpoint first. If any child
dies (the trainer included: killed, or exiting non-zero), everything is stopped and
``acs-train`` exits 1 naming it and how it ended ("the trainer was killed by SIGKILL").

Acting is paced to learning (``acs-trainer --pace``): once updates run, the agent waits for
new weights after ``publish_every * update_every / updates_per_step`` ticks on one version,
so the update-to-tick ratio of the hyperparameters holds where updates are slower than the server
(``--no-pace`` lets the agent run free; the trainer then drops the updates it cannot do).

``OUT`` (default ``runs/<scenario>-<algo>-<agents>a-s<seed>``) receives ``policy.pt`` (and its
``policy.pt.json`` sidecar), ``command.txt`` (the exact command line), ``hparams.json``, and
the logs of each process (``server.log``, ``trainer.log``, ``agent.log``).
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
from pathlib import Path
from typing import IO, Any

from tqdm import tqdm

from acs_bridge.client import Client
from acs_bridge.session import free_loopback_endpoint
from acs_bridge.wake_queue import WakeQueue
from acs_bridge.zenoh_config import add_zenoh_arguments, zenoh_options
from agents.learn.checkpoint import sidecar_path
from agents.learn.hparams import Hyperparameters
from agents.learn.overrides import parse_sets, resolve
from agents.learn.registry import learner_names
from apps.trainer import READY_LINE
from launch.output import say
from launch.procs import module, start, stop_all, wait_for_line
from launch.watch import SERVER_IDLE_EXIT_S, ChildExit, first_exit

SIM = "train"


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface of ``acs-train``."""
    p = argparse.ArgumentParser(prog="acs-train", description=__doc__.splitlines()[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--algo", choices=learner_names(), default="mardpg",
                   help="learner (agents.learn.registry)")
    p.add_argument("--engine", default="acs-like",
                   help="engine of the server (acs-server --engine: acs-like, mpe, jsbsim, "
                   "bluesky)")
    p.add_argument("--scenario", default="wargame", help="built-in name or TOML file")
    p.add_argument("--agents", type=int, default=3)
    p.add_argument("--worlds", type=int, default=16, help="K batched worlds")
    p.add_argument("--minutes", type=float, default=30.0)
    p.add_argument("--updates", type=int, default=None, help="stop after this many updates")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--resume", type=Path, default=None, help="continue from this checkpoint")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a hyperparameter (repeatable)")
    p.add_argument("--publish-every", type=int, default=10)
    p.add_argument("--checkpoint-every", type=float, default=60.0)
    p.add_argument("--no-pace", action="store_true",
                   help="let the agent act as fast as the server steps, even when updates "
                   "lag (the trainer then drops owed updates)")
    p.add_argument("--no-bar", action="store_true", help="no progress bar")
    add_zenoh_arguments(p)   # given to every child process
    return p


def resolve_hparams(args: argparse.Namespace) -> Hyperparameters:
    """The run's hyperparameters, checked before any process starts."""
    overrides = {"seed": args.seed, **parse_sets(args.set)}
    base = None
    if args.resume is not None:
        base = json.loads(sidecar_path(args.resume).read_text())["hparams"]
        overrides = parse_sets(args.set)
    return resolve(args.algo, overrides, base)


def child_commands(args: argparse.Namespace, endpoint: str, out: Path,
                   hp: Hyperparameters) -> dict[str, list[str]]:
    """Command lines of the server, trainer and agent."""
    zenoh_args = zenoh_options(args).argv()
    common = ["--sim", SIM, "--connect", endpoint, *zenoh_args]
    trainer = ["--algo", args.algo, "--out", str(out), "--publish-every",
               str(args.publish_every), "--checkpoint-every", str(args.checkpoint_every),
               "--scenario-source", args.scenario, "--minutes", str(args.minutes)]
    trainer += [x for key, value in hp.to_dict().items()
                for x in ("--set", f"{key}={json.dumps(value)}") if key != "algo"]
    if args.updates is not None:
        trainer += ["--updates", str(args.updates)]
    if not args.no_pace:
        trainer.append("--pace")
    if args.resume is not None:
        trainer += ["--resume", str(args.resume)]
    return {
        "server": module("apps.server", "--listen", endpoint, "--sim", SIM, "--engine",
                         args.engine, "--scenario", args.scenario, "--agents", str(args.agents),
                         "--worlds", str(args.worlds), "--seed", str(args.seed),
                         "--command-timeout", "30", "--idle-exit", str(SERVER_IDLE_EXIT_S),
                         "--log-level", "WARNING", *zenoh_args),
        "trainer": module("apps.trainer", *common, *trainer),
        "agent": module("apps.agent", *common, "--train", "--seed", str(args.seed),
                        "--idle-timeout", "60"),
    }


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
    """Move the bar to the line's elapsed time and show its numbers."""
    progress.n = min(total, int(line.get("elapsed_s", 0)))
    progress.set_postfix(ep=line.get("episodes"), reward=line.get("mean_reward"),
                         arrivals=line.get("arrivals"), detected=line.get("detections"),
                         upd=line.get("updates"), upd_s=line.get("updates_per_s"),
                         refresh=True)


def run(args: argparse.Namespace, out: Path, hp: Hyperparameters) -> int:
    """Start the three processes, follow the trainer, stop everything."""
    endpoint = free_loopback_endpoint()
    commands = child_commands(args, endpoint, out, hp)
    procs: list[subprocess.Popen] = []
    output: TrainerOutput | None = None
    failed = False
    logs = {name: (out / f"{name}.log").open("a") for name in commands}
    try:
        procs.append(start(commands["server"], stdout=logs["server"],
                                      stderr=subprocess.STDOUT))
        with Client(sim=SIM, connect=endpoint, agent="launcher", timeout_s=60.0,
                    commands=False, zenoh_options=zenoh_options(args)):
            pass   # the server answers info: it is up
        trainer = start(commands["trainer"], stdout=subprocess.PIPE,
                                   stderr=logs["trainer"], text=True)
        procs.append(trainer)
        wait_for_line(trainer, READY_LINE, timeout_s=120)
        procs.append(start(commands["agent"], stdout=logs["agent"],
                                      stderr=subprocess.STDOUT))
        output = TrainerOutput(trainer.stdout, out / "progress.jsonl")
        last = follow(output, {"server": procs[0], "agent": procs[2]}, args.minutes,
                      not args.no_bar)
        ended = ChildExit("trainer", trainer.wait(timeout=60))
        if not ended.ok:
            said = "" if last is None else f"; its last progress line: {json.dumps(last)}"
            raise RuntimeError(f"{ended}{said}")
        say(f"acs-train: finished: {json.dumps(last)}")
    except KeyboardInterrupt:
        print("acs-train: interrupted; stopping (the trainer saves its checkpoint)",
              file=sys.stderr)
    except (RuntimeError, TimeoutError, subprocess.TimeoutExpired) as exc:
        print(f"acs-train: error: {exc} (logs in {out})", file=sys.stderr)
        failed = True
    finally:
        stop_all(procs, timeout_s=60)
        if output is not None:
            output.join()
        for log in logs.values():
            log.close()
    checkpoint = out / "policy.pt"
    print(f"acs-train: checkpoint {checkpoint}" if checkpoint.exists()
          else "acs-train: no checkpoint written")
    return 0 if checkpoint.exists() and not failed else 1


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``acs-train``."""
    args = build_parser().parse_args(argv)
    try:
        hp = resolve_hparams(args)
    except (OSError, ValueError, KeyError) as exc:
        print(f"acs-train: error: {exc}", file=sys.stderr)
        return 2
    out = args.out or Path(f"runs/{Path(args.scenario).stem}-{args.algo}-{args.agents}a-"
                           f"s{args.seed}")
    out.mkdir(parents=True, exist_ok=True)
    raw = sys.argv[1:] if argv is None else argv
    (out / "command.txt").write_text(shlex.join(["acs-train", *raw]) + "\n")
    (out / "hparams.json").write_text(json.dumps(hp.to_dict(), indent=2) + "\n")
    for sig in (signal.SIGINT, signal.SIGTERM):   # also when started with SIGINT ignored
        signal.signal(sig, signal.default_int_handler)
    return run(args, out, hp)


if __name__ == "__main__":
    sys.exit(main())
