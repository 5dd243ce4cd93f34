"""The section of ``docs/results.md`` on learned policies flown alone (``study.learned``).

Reads the records of the learned-only runs (``run.json`` names a variant ``alone-...``); per
group, one row per seed and the mean of the seeds with a 95 % interval over seeds, on the
evaluation layouts and on the unseen ones, then one line per goal of ``results/learned.toml``:
reached or not, and by how much. Nothing here trains.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

from launch.atomic import write_bytes_atomic
from study.learned import SEEDS_NEEDED, Goal, goal_status
from study.results_doc import (
    ALGO_NAMES,
    MIN_EPISODES,
    RunRecord,
    interval_text,
    png_of,
    seed_mean,
)

ALONE = "alone-"
"""The variant prefix of a learned-only run."""
HEADER = ("| group | seed | updates | steps per episode | arrivals per episode | "
          "UAVs detected per episode | success | success, unseen layouts |\n"
          "|---|---:|---:|---:|---:|---:|---:|---:|")
"""Columns of the learned-only table."""
METRICS = ("steps_per_episode", "arrivals_per_episode", "detections_per_episode")


def is_alone(record: RunRecord) -> bool:
    """Whether the record is a learned-only run."""
    return str(record.run.get("variant", "")).startswith(ALONE)


def _groups(records: list[RunRecord]) -> dict[str, list[RunRecord]]:
    groups: dict[str, list[RunRecord]] = defaultdict(list)
    for record in sorted(records, key=lambda r: (r.name.rsplit("-s", 1)[0], r.run["seed"])):
        groups[record.name.rsplit("-s", 1)[0]].append(record)
    return groups


def _unseen(record: RunRecord) -> str:
    return "—" if record.unseen is None else f"{record.unseen['success_rate']:.1%}"


def _updates(record: RunRecord) -> str:
    return str(record.progress[-1].get("updates", "—")) if record.progress else "—"


def _row(group: str, record: RunRecord) -> str:
    r = record.report
    cells = [interval_text(k, r[k], r[k + "_ci95"]) for k in METRICS]
    return (f"| `{group}` | {record.run['seed']} | {_updates(record)} | {' | '.join(cells)} | "
            f"{r['success_rate']:.1%} | {_unseen(record)} |")


def means(members: list[RunRecord]) -> dict[str, tuple[float, float]]:
    """Mean over seeds and 95 % interval of the success rate and every metric."""
    out = {k: seed_mean(members, k) for k in (*METRICS, "success_rate")}
    unseen = [m for m in members if m.unseen is not None]
    if len(unseen) == len(members):
        rates = [m.unseen["success_rate"] for m in members]
        out["unseen_success_rate"] = (sum(rates) / len(rates), 0.0)
    return out


def _mean_row(group: str, members: list[RunRecord]) -> str:
    m = means(members)
    cells = [interval_text(k, *m[k]) for k in METRICS]
    success, half = m["success_rate"]
    unseen = m.get("unseen_success_rate")
    return (f"| **{group}** | mean of {len(members)} | — | {' | '.join(cells)} | "
            f"{success:.1%} ± {half:.1%} | {'—' if unseen is None else f'{unseen[0]:.1%}'} |")


def goal_lines(goal_list: list[Goal], groups: dict[str, list[RunRecord]]) -> list[str]:
    """One line per goal: the best group of its task and learner (one with all its seeds
    first), reached or not; one with fewer than :data:`SEEDS_NEEDED` seeds is not judged."""
    lines = []
    for goal in goal_list:
        prefix = f"{goal.task}-{goal.algo}-{ALONE}"
        candidates = {g: ms for g, ms in groups.items() if g.startswith(prefix)}
        if not candidates:
            lines.append(f"- {goal.task}, {goal.algo}: **not run yet**")
            continue
        best = max(candidates, key=lambda g: (len(candidates[g]) >= SEEDS_NEEDED,
                                              means(candidates[g])["success_rate"][0]))
        m = {k: v[0] for k, v in means(candidates[best]).items()}
        rival = None
        if goal.beats:
            rivals = [ms for g, ms in groups.items()
                      if g.startswith(f"{goal.task}-{goal.beats}-{ALONE}")]
            rival = max((means(ms)["success_rate"][0] for ms in rivals), default=None)
        reached, missed = goal_status(goal, m, rival)
        seeds = len(candidates[best])
        if seeds < SEEDS_NEEDED:
            verdict = f"**not judged**: {seeds} of {SEEDS_NEEDED} seeds run"
        else:
            verdict = "**reached**" if reached else "**missed**: " + "; ".join(missed)
        lines.append(f"- {goal.task}, {goal.algo} (best group `{best}`, "
                     f"{seeds} seed{'' if seeds == 1 else 's'}): {m['success_rate']:.1%} success, "
                     f"{m['steps_per_episode']:.1f} steps, "
                     f"{m['arrivals_per_episode']:.2f} arrivals — {verdict}")
    return lines


def plot_curves(records: list[RunRecord], title: str) -> bytes:
    """PNG of each run's training arrivals against its updates (top) and its wall-clock
    minutes (bottom): the learners side by side at equal updates and at equal time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"maddpg": "tab:blue", "mardpg": "tab:red"}
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 6))
    for record in records:
        points = [q for q in record.progress if q.get("arrivals") is not None
                  and q.get("episodes", 0) >= MIN_EPISODES]
        if not points:
            continue
        algo = record.run["algo"]
        style = {"color": colours.get(algo, "gray"), "alpha": 0.8,
                 "label": f"{ALGO_NAMES.get(algo, algo)} {record.run.get('variant', '')} "
                 f"seed {record.run['seed']}"}
        arrivals = [q["arrivals"] for q in points]
        top.plot([q["updates"] for q in points], arrivals, **style)
        bottom.plot([q["elapsed_s"] / 60 for q in points], arrivals, **style)
    top.set_xlabel("updates")
    bottom.set_xlabel("training wall-clock, minutes (2-core machine)")
    for ax in (top, bottom):
        ax.set_ylabel("arrivals per episode\n(last 100 training episodes)")
        ax.grid(alpha=0.3)
    top.set_title(f"{title}: learning curves at equal updates and equal time")
    top.legend(fontsize=7)
    return png_of(fig)


def _figures(groups: dict[str, list[RunRecord]], docs: Path) -> list[str]:
    """One learning-curve figure per task (every learner and group of it); their links."""
    tasks: dict[str, list[RunRecord]] = defaultdict(list)
    for members in groups.values():
        first = members[0].run
        tasks[f"{first['scenario']}{first['agents']}"] += members
    links = []
    for task, members in sorted(tasks.items()):
        figure = docs / "figures" / f"learning-alone-{task}.png"
        write_bytes_atomic(figure, plot_curves(members, task))
        links.append(f"![learning curves of the learned-only runs, {task}]"
                     f"(figures/{figure.name})")
    return links


def learned_parts(records: list[RunRecord], goal_list: list[Goal],
                  changes: dict[str, str], docs: Path | None = None) -> list[str]:
    """The section: what the runs are, the goals, one table of every group, and (with
    ``docs``) the learning curves of each task, written into ``docs/figures``."""
    alone = [r for r in records if is_alone(r)]
    if not alone:
        return []
    groups = _groups(alone)
    rows = []
    for group, members in groups.items():
        rows += [_row(group, m) for m in members]
        if len(members) > 1:
            rows.append(_mean_row(group, members))
    legend = [f"- `{g}`: {changes.get(g, '')}" for g in groups]
    return ["## Learned policies flown alone",
            "Trained through the gateway, then evaluated with `acs-eval --flight actor`: the "
            "actor's command is what flies, with no radar shield and no terminal homing, "
            "whatever rule taught it in training. Each run is evaluated over the 1000 "
            "evaluation episodes and over 200 episodes of layouts never used in training or "
            "tuning (`eval-unseen.json`). Means are over seeds, with a 95 % interval over "
            "the seeds' means.",
            "### Goals", "\n".join(goal_lines(goal_list, groups)),
            "### Runs", "\n".join(legend), "\n".join([HEADER, *rows]),
            *(_figures(groups, docs) if docs is not None else [])]
