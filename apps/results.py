"""``acs-results``: reproduce the paper's Table 1 and write ``docs/results.md``.

    acs-results                 # train + evaluate every missing run, ship the best, write the doc
    acs-results --render-only   # rewrite docs/results.md and its plots from results/
                                # (the episode picture is redrawn only after shipping)
    acs-results --only wargame3-mardpg-s0 --minutes 30
    acs-results --ablation      # the ablation rows and the best variant's full runs
    acs-results --peers         # TorchRL's MAPPO and MADDPG (the peers extra)
    acs-results --flown         # trained checkpoints flown with other flight options
    acs-results --learned       # learned policies flown alone (results/learned.toml)

Runs already recorded in ``results/`` are skipped, so an interrupted reproduction continues
where it stopped (delete ``results/<run>/`` to redo one). A full reproduction with the
defaults takes about 1 h 45 min on a 2-core machine: two runs at a time, the greedy
references, then the JSBSim transfer evaluation (about 20 minutes).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from datetime import date
from pathlib import Path
from typing import Any

from tqdm import tqdm

from agents.pilots.shipped import best_group
from launch.cli import command_parser, positive_float, positive_int
from study import episode_pictures
from study.ablation import ablation_runs
from study.flown import FlownRun, execute_flown, flown_runs
from study.learned import learned_runs
from study.peer_runs import PeerRun, execute_peer, peer_runs, peers_installed
from study.reproduce import (
    POLICIES_DIR,
    REFERENCES,
    RESULTS_DIR,
    Run,
    default_runs,
    execute,
    execute_reference,
    execute_transfer,
    is_done,
    ship_best,
)
from study.results_doc import episodes_figure, render

INTRO_FILE = "intro.md"
"""The page's introduction, in the results folder (Markdown, written by hand)."""
COMMENTARY_FILE = "commentary.md"
"""The commentary after the tables, in the results folder (Markdown, figures quoted from
docs/training.md)."""


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface of ``acs-results``."""
    p = command_parser("acs-results", __doc__)
    p.add_argument("--minutes", type=positive_float, default=12.0,
                   help="training budget of each wargame run (at most 30 for the goals)")
    p.add_argument("--spread-minutes", type=positive_float, default=5.0,
                   help="training budget of each spread run")
    p.add_argument("--only", nargs="+", default=None, metavar="RUN",
                   help="only these runs (names as in results/, e.g. wargame3-mardpg-s0)")
    p.add_argument("--ablation", action="store_true",
                   help="the ablation's rows and full runs (study.ablation) instead of "
                   "Table 1 (the best full run of any kind is shipped)")
    p.add_argument("--peers", action="store_true",
                   help="train and evaluate TorchRL's MAPPO and MADDPG on the 3-UAV wargame, "
                   "30 minutes each (needs: pip install -e '.[peers]')")
    p.add_argument("--learned", action="store_true",
                   help="the learned-only groups of results/learned.toml (study.learned): "
                   "trained, flown alone, evaluated on two layout seeds; ships the best")
    p.add_argument("--flown", action="store_true",
                   help="evaluate trained checkpoints flown with other flight options "
                   "(study.flown; no training), then ship the best")
    p.add_argument("--render-only", action="store_true",
                   help="train nothing: rewrite docs/results.md from results/")
    p.add_argument("--jobs", type=positive_int, default=2,
                   help="runs side by side (each trainer keeps one core busy)")
    p.add_argument("--transfer", action=argparse.BooleanOptionalAction, default=True,
                   help="fly the best wargame-3 policy on the jsbsim engine too (1000 "
                   "episodes, about 20 minutes)")
    p.add_argument("--results", type=Path, default=RESULTS_DIR, help="the run records")
    p.add_argument("--docs", type=Path, default=Path("docs"), help="where the page goes")
    return p


def run_all(todo: Sequence[Run | PeerRun | FlownRun], results: Path, jobs: int,
            execute_one: Callable[[Any, Path], dict[str, Any]] = execute) -> None:
    """Train and evaluate ``todo`` with ``execute_one``, ``jobs`` at a time: a progress bar
    over runs on a terminal, a plain line per finished run (done, of how many, the time so
    far) in a log file.

    Each run's trainer is one busy thread, so on a 2-core machine two runs side by side
    gather nearly twice the experience per wall-clock minute of one alone.
    """
    terminal = sys.stderr.isatty()
    start = time.monotonic()
    with tqdm(total=len(todo), desc="reproduction", unit="run", disable=not terminal) as bar, \
            ThreadPoolExecutor(max_workers=jobs) as pool:
        futures = {pool.submit(execute_one, run, results): run for run in todo}
        for done, future in enumerate(as_completed(futures), start=1):
            run, report = futures[future], future.result()
            bar.update(1)
            tqdm.write(f"{run.name}: {report['steps_per_episode']:.1f} steps, "
                       f"{report['arrivals_per_episode']:.2f} arrivals, "
                       f"{report['detections_per_episode']:.2f} detected per episode")
            if not terminal:
                print(f"reproduction: {done}/{len(todo)} runs done after "
                      f"{(time.monotonic() - start) / 60:.1f} min", file=sys.stderr, flush=True)


TRANSFER_TASK = "wargame3"
"""The task whose best policy is flown on the jsbsim engine."""


def run_references(runs: list[Run], results: Path) -> None:
    """Evaluate every scripted reference policy on every task of ``runs`` not yet recorded."""
    for scenario, agents in sorted({(r.scenario, r.agents) for r in runs}):
        for policy in REFERENCES:
            name = f"{scenario}{agents}-{policy}"
            if not (results / name / "eval.json").exists():
                report = execute_reference(scenario, agents, results, policy)
                print(f"{name}: {report['steps_per_episode']:.1f} steps, "
                      f"{report['arrivals_per_episode']:.2f} arrivals, "
                      f"{report['success_rate']:.1%} success")


def redraw_episodes(docs: Path) -> None:
    """Fly and draw the 3-UAV wargame's first evaluation episodes again (the shipped best
    may have changed: :mod:`study.episode_pictures`); a failure is only warned about,
    the page then shows the picture already there, if any."""
    out = docs / "figures" / episodes_figure(episode_pictures.SCENARIO, episode_pictures.AGENTS)
    if episode_pictures.main(["--out", str(out)]) != 0:
        print(f"acs-results: warning: {out} was not redrawn", file=sys.stderr)


def guarded(work: Callable[[], None]) -> int:
    """Run ``work``: 0, or the exit status its interruption (130) or failure (1) calls for,
    said on stderr; finished runs are kept either way."""
    try:
        work()
    except KeyboardInterrupt:
        print("acs-results: interrupted; finished runs are kept", file=sys.stderr)
        return 130
    except RuntimeError as exc:
        print(f"acs-results: error: {exc}", file=sys.stderr)
        return 1
    return 0


def write_page(args: argparse.Namespace) -> int:
    """Rewrite ``docs/results.md`` from the records; exit status 0."""
    intro = (args.results / INTRO_FILE).read_text()
    doc = render(args.results, args.docs, intro + f"\nPage written {date.today()}.\n",
                 (args.results / COMMENTARY_FILE).read_text())
    print(f"wrote {doc}")
    return 0


def ship(results: Path) -> dict[str, str]:
    """Ship the best checkpoint of every group of Table-1 runs, and of the ablation's full runs
    and flown copies the one that beats its task's shipped best
    (:func:`~study.reproduce.ship_best`), saying what was shipped."""
    shipped = ship_best(default_runs(), results)
    challengers = [*(r for r in ablation_runs() if r.variant.endswith("-full")), *flown_runs(),
                   *learned_runs()]
    shipped.update(ship_best(challengers, results, winners_only=True))
    for group, name in shipped.items():
        print(f"shipped {name} as policies/{group}/policy.pt")
    return shipped


def run_flown(args: argparse.Namespace) -> int:
    """``--flown``: evaluate the missing flown copies, ship the best, rewrite the page."""
    runs = [r for r in flown_runs() if not args.only or r.name in args.only]
    if not runs:
        print(f"acs-results: error: --flown knows only {[r.name for r in flown_runs()]}",
              file=sys.stderr)
        return 2
    if not args.render_only:
        todo = [r for r in runs if not (args.results / r.name / "eval.json").exists()]
        status = guarded(lambda: run_all(todo, args.results, args.jobs, execute_flown))
        if status:
            return status
        ship(args.results)
        redraw_episodes(args.docs)
    return write_page(args)


def run_peers(args: argparse.Namespace) -> int:
    """``--peers``: train and evaluate the missing peer runs, then rewrite the page."""
    runs = peer_runs()
    if args.only:
        runs = [r for r in runs if r.name in args.only]
        if not runs:
            print(f"acs-results: error: --peers knows only {[r.name for r in peer_runs()]}",
                  file=sys.stderr)
            return 2
    todo = [r for r in runs if not (args.results / r.name / "eval.json").exists()]
    if todo and not args.render_only:
        if not peers_installed():
            print("acs-results: error: --peers needs TorchRL: pip install -e '.[peers]'",
                  file=sys.stderr)
            return 2
        status = guarded(lambda: run_all(todo, args.results, args.jobs, execute_peer))
        if status:
            return status
    return write_page(args)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``acs-results``."""
    args = build_parser().parse_args(argv)
    if args.peers:
        return run_peers(args)
    if args.flown:
        return run_flown(args)
    if args.learned:
        runs = learned_runs()
    elif args.ablation:
        runs = ablation_runs()
    else:
        runs = default_runs(args.minutes, args.spread_minutes)
    if args.only:
        unknown = sorted(set(args.only) - {r.name for r in runs})
        if unknown:
            print(f"acs-results: error: unknown run(s) {unknown}; known: "
                  f"{[r.name for r in runs]}", file=sys.stderr)
            return 2
        runs = [r for r in runs if r.name in args.only]
    if not args.render_only:
        todo = [r for r in runs if not is_done(r, args.results)]

        def train_missing() -> None:
            run_all(todo, args.results, args.jobs)
            if not (args.ablation or args.learned):   # references belong to Table 1
                run_references(runs, args.results)

        status = guarded(train_missing)
        if status:
            return status
        shipped = ship(args.results)
        source = shipped.get(best_group(TRANSFER_TASK, POLICIES_DIR) or "")
        if args.transfer and source and not (args.results / f"{source}-on-jsbsim").exists():
            try:
                report = execute_transfer(source, "jsbsim", args.results)
            except RuntimeError as exc:
                print(f"acs-results: error: {exc}", file=sys.stderr)
                return 1
            print(f"{source} on jsbsim: {report['steps_per_episode']:.1f} steps, "
                  f"{report['arrivals_per_episode']:.2f} arrivals")
        redraw_episodes(args.docs)
    return write_page(args)


EXIT_CODES = {0: "the runs asked for are recorded and the page is written",
              1: "a run or the transfer evaluation failed",
              2: "bad flags or unknown run names",
              130: "interrupted (Ctrl-C); finished runs stay recorded"}
"""What each exit status of ``acs-results`` means."""


if __name__ == "__main__":
    sys.exit(main())
