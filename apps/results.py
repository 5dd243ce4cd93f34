"""``acs-results``: reproduce the paper's Table 1 and write ``docs/results.md``.

    acs-results                 # train + evaluate every missing run, ship the best, write the doc
    acs-results --render-only   # rewrite docs/results.md and its plots from results/
                                # (the episode picture is redrawn only after shipping)
    acs-results --only wargame3-mardpg-s0 --minutes 30
    acs-results --ablation      # issue 13: the ablation rows and the best variant's full runs
    acs-results --peers         # issue 13: TorchRL's MAPPO and MADDPG (the peers extra)
    acs-results --flown         # issue 13: trained checkpoints flown behind another shield

Runs already recorded in ``results/`` are skipped, so an interrupted reproduction continues
where it stopped (delete ``results/<run>/`` to redo one). A full reproduction with the
defaults takes about 1 h 45 min on a 2-core machine: two runs at a time, the greedy
references, then the JSBSim transfer evaluation (about 20 minutes).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from datetime import date
from pathlib import Path
from typing import Any

from tqdm import tqdm

from agents.pilots.shipped import best_group
from study import episode_pictures
from study.ablation import ablation_runs
from study.flown import FlownRun, execute_flown, flown_runs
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

INTRO = """\
# Results: the paper's Table 1 on our gateway

Written by `acs-results` (`apps/results.py`) from the run records in `results/`; rerun
`acs-results --render-only` to rebuild this page and its plots, or `acs-results` to redo the
missing runs first. Every run trained through the real gateway (server, agent and trainer as
separate processes over Zenoh, `acs-train`) on the 2-core development machine, with the
wall-clock budget shown, and was evaluated by `acs-eval` over 1000 episodes (32 worlds, layout
seed 12345, no exploration noise). Intervals are 95% normal intervals over episodes; the
"mean of seeds" rows give the mean of the seed means and a 95% interval over seeds. The
paper reports single numbers with no interval or seed count. Training time is the
wall-clock of `acs-train`, start-up included; runs trained two at a time (each trainer keeps
one core busy), and other work shared the machine, so it is an upper bound on what the same
run needs on a quiet machine. A "continues" run resumed another's final checkpoint (replay
buffer refilled) and its time includes the run it continues.

Rewards include our progress and boundary terms (docs/scenarios.md, Reward); the metrics
below do not depend on the reward. The best checkpoint of each algorithm and scenario is
shipped in `policies/` (`policies/<scenario><N>-<algo>/policy.pt`, with `origin.json` naming
its run); `policies/best.json` names the best of each task, which `acs-demo` and
`acs-agent --shipped` fly.
"""


READING = """\
## Reading these numbers

- **Where the recurrent actor does not help.** Our observation is Markov (every UAV sees its
  own state, the other UAVs, the radars, the targets and which targets are found;
  docs/scenarios.md), so an LSTM has nothing to remember that the input does not already
  hold. Per update, fast-MARDPG and MADDPG learn alike early on; but a fast-MARDPG update
  (LSTM forward and backward over 32 windows of 8 + 4 steps, for each of 3 actors) costs
  about 2.7 times a MADDPG update on this CPU (docs/training.md, Second round), so within the
  same wall-clock it gets a third to a fifth of the updates (see `updates` in
  `results/<run>/progress.jsonl`: 11k against 55k in 12 minutes for seed 2), and MADDPG
  only takes off after 7k-15k updates. It is slower per update later on too: the seed
  continued to 30 minutes (26k updates) trains at about 1.9 arrivals with exploration noise,
  where MADDPG was at 2.8 after 21k, and its deterministic evaluation is worse than its noisy
  training episodes (1.19 arrivals), which suggests the noise-free recurrent policy gets stuck
  where the noise shakes it loose.
- **Where memory should matter: `wargame_po`.** With radars seen only within 3 km (masked
  otherwise, targets known; docs/scenarios.md), MADDPG and fast-MARDPG were trained side by
  side for 30 minutes each (seeds 0, 1 and 2, 16 Dec): MADDPG 94.6k-108k updates, 8.9-11.3 %
  success, 429-469 steps, 2.74-2.79 arrivals; fast-MARDPG 19.3k-27.3k updates (4-5 times
  fewer), 1.0-3.4 %, 840-960 steps, 1.30-1.85 arrivals. So within the same wall clock MADDPG
  wins on the partially observed task as on the full one, on every seed; the LSTM's memory
  does not make up for a quarter of the updates.
- **Peers (TorchRL, issue 13 part 4).** TorchRL 0.15's MAPPO and MADDPG, built as its
  tutorials build them and not tuned (the issue asks for them unchanged), trained 30 minutes
  each through our PettingZoo env, two at a time as our runs were (16 Dec, 19:25-19:55):
  0.0 % and 0.1 % success, 0.06 and 0.58 arrivals per episode. Every learner of ours beats
  them in the same or less wall clock (MADDPG, 30 minutes: 3.3 %, 2.05 arrivals; 12 minutes:
  7.6 %, 2.73). What was measured on the way: a PettingZoo env is one world, so they saw
  444k-463k env steps in 30 minutes (about 250 a second through the Zenoh lockstep), where
  ours learn from 32 batched worlds (1.1 M-3.4 M); TorchRL's MADDPG starts and stays at full
  speed (35.0 m/s on every step after training), since its `TanhDelta` saturates the speed
  output on our [12, 35] m/s box
  (docs/peers.md), and its UAVs collide 11 times an episode; MAPPO's 6,000-frame batches give
  it 74 iterations in the budget. A batched env for TorchRL (our K-world server as a
  vectorised env) is what they would need first.
- **Steps.** An episode ends when every target is found; episodes where that never happens
  count their 1000 steps, so the steps column mixes speed and failure.
- **Detections.** Without a shield no learned policy keeps its UAVs out of the radars: about
  2 of 3 (3 of 4) UAVs are seen at some point of an episode, more than by the greedy policy,
  which ignores radars (see its rows). A detection penalty five times larger does not fix it:
  it costs most of the arrivals and barely changes detections (docs/training.md, Third
  round). Behind the radar shield's version 2, 0.02 UAVs are seen per episode.
- **The paper's numbers** come with no interval, seed count or training time; its task may
  be harder than ours (our greedy policy already beats its Table 1 on steps and arrivals).
- **Issue 13 (avoiding the radars).** Of the options tried (a decision interval, planner
  demonstrations with behaviour cloning, rewards without the distance term, measured along
  radar-free routes or with radars that repel, a longer horizon, a radar shield and terminal
  homing), the shield and the homing move success far. Shield version 2, which judges the
  heading the UAV will really fly each tick: trained with it for 30 minutes, MADDPG succeeds
  in 67-78 % of the 3-UAV evaluation episodes (3 seeds, mean 74.0 %); most of the rest run out
  of steps with a UAV circling near the last target. Terminal homing (a UAV within
  `homing_m` of its nearest unfound target flies straight at it, the shield still guarding
  it) ends those orbits: the same three checkpoints flown with 1 km of it succeed in 97.1-97.9 %
  (mean 97.6 %, 319.0 steps, 2.99 arrivals), and three runs trained with it in 97.2-98.0 %
  (mean 97.7 %, 306.0 steps, 3.00 arrivals), which reaches the 3-UAV goal and ships; 4-UAV
  runs trained with 1 km of it succeed in 77.7-83.3 % (mean 80.4 %, 518.3 steps, 3.72
  arrivals: short of 3.8), and flown with 1.5 km in 93.6-95.1 % (mean 94.2 %, 376.5 steps,
  3.95 arrivals); trained with 1.5 km, in 95.9-97.2 % (mean 96.7 %, 338.7 steps, 3.98
  arrivals), which reaches the 4-UAV goal and ships. The homing is a fixed rule, and
  the paths stay about twice the planner's. The machine was loaded by other work during these
  runs: compare rows by their `updates` column, not their minutes. docs/training.md (Options
  for avoiding the radars, Fourth to Seventh rounds) says what was tried.
"""
"""Fixed commentary after the tables (its figures are quoted from docs/training.md)."""


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface of ``acs-results``."""
    p = argparse.ArgumentParser(prog="acs-results", description=__doc__.splitlines()[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--minutes", type=float, default=12.0,
                   help="training budget of each wargame run (the issue allows up to 30)")
    p.add_argument("--spread-minutes", type=float, default=5.0,
                   help="training budget of each spread run")
    p.add_argument("--only", nargs="+", default=None, metavar="RUN",
                   help="only these runs (names as in results/, e.g. wargame3-mardpg-s0)")
    p.add_argument("--ablation", action="store_true",
                   help="issue 13's ablation rows and full runs (study.ablation) "
                   "instead of Table 1 (the best full run of any kind is shipped)")
    p.add_argument("--peers", action="store_true",
                   help="issue 13 part 4: train and evaluate TorchRL's MAPPO and MADDPG on the "
                   "3-UAV wargame, 30 minutes each (needs: pip install -e '.[peers]')")
    p.add_argument("--flown", action="store_true",
                   help="issue 13: evaluate trained checkpoints flown behind another radar "
                   "shield (study.flown; no training), then ship the best")
    p.add_argument("--render-only", action="store_true",
                   help="train nothing: rewrite docs/results.md from results/")
    p.add_argument("--jobs", type=int, default=2,
                   help="runs side by side (each trainer keeps one core busy)")
    p.add_argument("--no-transfer", dest="transfer", action="store_false",
                   help="skip flying the best wargame-3 policy on the jsbsim engine "
                   "(1000 episodes, about 20 minutes)")
    p.add_argument("--results", type=Path, default=RESULTS_DIR)
    p.add_argument("--docs", type=Path, default=Path("docs"))
    return p


def run_all(todo: Sequence[Run | PeerRun | FlownRun], results: Path, jobs: int,
            execute_one: Callable[[Any, Path], dict[str, Any]] = execute) -> None:
    """Train and evaluate ``todo`` with ``execute_one``, ``jobs`` at a time, with a progress
    bar over runs.

    Each run's trainer is one busy thread, so on a 2-core machine two runs side by side
    gather nearly twice the experience per wall-clock minute of one alone.
    """
    with tqdm(total=len(todo), desc="reproduction", unit="run") as bar, \
            ThreadPoolExecutor(max_workers=jobs) as pool:
        futures = {pool.submit(execute_one, run, results): run for run in todo}
        for future in as_completed(futures):
            run, report = futures[future], future.result()
            bar.update(1)
            tqdm.write(f"{run.name}: {report['steps_per_episode']:.1f} steps, "
                       f"{report['arrivals_per_episode']:.2f} arrivals, "
                       f"{report['detections_per_episode']:.2f} detected per episode")


TRANSFER_TASK = "wargame3"
"""The task whose best policy is flown on the jsbsim engine (issue 6, part 5)."""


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
    doc = render(args.results, args.docs, INTRO + f"\nPage written {date.today()}.\n",
                 READING)
    print(f"wrote {doc}")
    return 0


def ship(results: Path) -> dict[str, str]:
    """Ship the best checkpoint of every group of Table-1 runs, and of the ablation's full runs
    and flown copies the one that beats its task's shipped best
    (:func:`~study.reproduce.ship_best`), saying what was shipped."""
    shipped = ship_best(default_runs(), results)
    challengers = [*(r for r in ablation_runs() if r.variant.endswith("-full")), *flown_runs()]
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
    if args.minutes <= 0 or args.spread_minutes <= 0 or args.jobs < 1:
        print("acs-results: error: --minutes and --spread-minutes must be positive, "
              "--jobs at least 1",
              file=sys.stderr)
        return 2
    if args.peers:
        return run_peers(args)
    if args.flown:
        return run_flown(args)
    runs = ablation_runs() if args.ablation else default_runs(args.minutes, args.spread_minutes)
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
            if not args.ablation:   # the references and shipping belong to Table 1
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


if __name__ == "__main__":
    sys.exit(main())
