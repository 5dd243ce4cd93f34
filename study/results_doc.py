"""``docs/results.md`` and its learning-curve plots, written from the run records in ``results/``.

Nothing here trains or evaluates: it reads ``results/<run>/run.json``, ``eval.json`` and
``progress.jsonl`` (see :mod:`study.reproduce`) and writes Markdown and PNG files, so the
document can be rebuilt at any time from what is committed.
"""

from __future__ import annotations

import io
import json
import math
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from launch.atomic import write_bytes_atomic

PAPER_TABLE_1 = {
    ("wargame", 3, "maddpg"): (534.0, 1.89),
    ("wargame", 3, "mardpg"): (429.0, 2.23),
    ("wargame", 4, "maddpg"): (828.0, 0.93),
    ("wargame", 4, "mardpg"): (612.0, 2.02),
}
"""The paper's Table 1: (scenario, agents, algorithm) -> (steps, arrivals) per episode."""

ALGO_NAMES = {"maddpg": "MADDPG", "mardpg": "fast-MARDPG", "greedy": "greedy (scripted)",
              "planner": "radar-aware planner (scripted)"}
REFERENCE_LABELS = {"greedy": "greedy scripted policy (reference, no learning)",
                    "planner": "radar-aware planner (scripted ceiling, knows the layout)"}
"""Row labels of the scripted references (``study.reproduce.REFERENCES``)."""
"""How each algorithm is named in the document."""

METRICS = ("steps_per_episode", "arrivals_per_episode", "detections_per_episode",
           "collisions_per_episode")
"""Report keys shown with their 95% intervals."""


@dataclass(frozen=True)
class RunRecord:
    """One recorded run: what it was, how it trained, how it scored."""

    name: str
    """Folder name under ``results/``."""
    run: dict[str, Any]
    """``run.json``: scenario, agents, algo, seed, minutes, commands, hparams."""
    report: dict[str, Any]
    """``eval.json`` without per-episode rows."""
    progress: list[dict[str, Any]]
    """The trainer's progress lines (empty for scripted references)."""
    unseen: dict[str, Any] | None = None
    """``eval-unseen.json``: the evaluation on layouts never used in training or tuning."""

    @property
    def key(self) -> tuple[str, int, str]:
        """(scenario, agents, algorithm)."""
        return self.run["scenario"], int(self.run["agents"]), self.run["algo"]


def load_records(results: Path) -> list[RunRecord]:
    """Every run under ``results`` whose evaluation is recorded, sorted by name."""
    records = []
    for folder in sorted(p for p in results.iterdir() if (p / "eval.json").exists()):
        progress_path = folder / "progress.jsonl"
        progress = ([json.loads(line) for line in progress_path.read_text().splitlines()
                     if line.strip()] if progress_path.exists() else [])
        unseen = folder / "eval-unseen.json"
        records.append(RunRecord(folder.name, json.loads((folder / "run.json").read_text()),
                                 json.loads((folder / "eval.json").read_text()), progress,
                                 json.loads(unseen.read_text()) if unseen.exists() else None))
    return records


def interval_text(key: str, mean: float, half: float) -> str:
    """``mean ± half``: steps to 0.1, per-episode counts to 0.01."""
    digits = 1 if key.startswith("steps") else 2
    return f"{mean:.{digits}f} ± {half:.{digits}f}"


def report_cell(report: dict[str, Any], key: str) -> str:
    """A report's metric with its 95 % interval, as a table cell."""
    return interval_text(key, report[key], report[key + "_ci95"])


def _train_minutes(record: RunRecord) -> str:
    wall = record.run.get("train_wall_s")
    return "—" if wall is None else f"{wall / 60:.1f}"


def table_row(label: str, record: RunRecord) -> str:
    """One row of a results table (the columns of :data:`HEADER`) for ``record``."""
    r = record.report
    return (f"| {label} | {r['episodes']} | {report_cell(r, 'steps_per_episode')} | "
            f"{report_cell(r, 'arrivals_per_episode')} | "
            f"{report_cell(r, 'detections_per_episode')} | "
            f"{report_cell(r, 'collisions_per_episode')} | {r['success_rate']:.1%} | "
            f"{_train_minutes(record)} |")


HEADER = ("| run | episodes | steps per episode | arrivals per episode | UAVs detected per "
          "episode | collisions per episode | success | training (min) |\n"
          "|---|---:|---:|---:|---:|---:|---:|---:|")
"""Columns of every results table (values: mean ± 95% interval half-width)."""


def seed_mean(records: list[RunRecord], key: str) -> tuple[float, float]:
    """Mean over seeds of a metric and a 95% interval over the seed means (0 for one seed)."""
    values = [r.report[key] for r in records]
    mean = sum(values) / len(values)
    if len(values) < 2:
        return mean, 0.0
    var = sum((v - mean) ** 2 for v in values) / (len(values) - 1)
    return mean, 1.96 * math.sqrt(var / len(values))


def table_section(scenario: str, agents: int, records: list[RunRecord]) -> str:
    """Markdown for one (scenario, agents): the paper's rows, ours per seed, the seed means."""
    lines = [HEADER]
    by_algo: dict[str, list[RunRecord]] = defaultdict(list)
    continued: dict[str, list[RunRecord]] = defaultdict(list)
    for record in records:
        (continued if record.run.get("continues") else by_algo)[record.run["algo"]].append(record)
    for algo in ("maddpg", "mardpg"):
        if (scenario, agents, algo) in PAPER_TABLE_1:
            steps, arrivals = PAPER_TABLE_1[(scenario, agents, algo)]
            lines.append(f"| paper, {ALGO_NAMES[algo]} | — | {steps:.0f} | {arrivals:.2f} | — "
                         f"| — | — | — |")
    for algo in ("maddpg", "mardpg", *REFERENCE_LABELS):
        for record in sorted(by_algo.get(algo, []) + continued.get(algo, []),
                             key=lambda r: (r.run["seed"], bool(r.run.get("continues")))):
            label = REFERENCE_LABELS.get(algo, f"ours, {ALGO_NAMES[algo]}, "
                                               f"seed {record.run['seed']}")
            if record.run.get("continues"):
                label += f" (continues {record.run['continues']})"
            lines.append(table_row(label, record))
        if len(by_algo.get(algo, [])) > 1:
            lines.append(_mean_of_seeds(f"ours, {ALGO_NAMES[algo]}", by_algo[algo]))
    return "\n".join(lines)


def goal_lines(records: list[RunRecord]) -> list[str]:
    """One line per paper goal for fast-MARDPG: reached or not, by its best seed and mean."""
    lines = []
    for agents in (3, 4):
        steps_goal, arrivals_goal = PAPER_TABLE_1[("wargame", agents, "mardpg")]
        for who, algos in (("fast-MARDPG", ("mardpg",)), ("any learner", ("maddpg", "mardpg"))):
            runs = [r for r in records if r.key[:2] == ("wargame", agents)
                    and r.key[2] in algos]
            if not runs:
                lines.append(f"- wargame, {agents} UAVs, {who}: no run recorded yet.")
                continue
            best = max(runs, key=lambda r: (r.report["arrivals_per_episode"],
                                            -r.report["steps_per_episode"]))
            b = best.report
            reached = (b["steps_per_episode"] <= steps_goal
                       and b["arrivals_per_episode"] >= arrivals_goal)
            lines.append(
                f"- wargame, {agents} UAVs, {who}, goal at most {steps_goal:.0f} steps and at "
                f"least {arrivals_goal:.2f} arrivals: "
                f"**{'reached' if reached else 'not reached'}** — "
                f"best run ({best.name}) {b['steps_per_episode']:.1f} steps, "
                f"{b['arrivals_per_episode']:.2f} arrivals, "
                f"{b['detections_per_episode']:.2f} UAVs detected per episode, "
                f"in {_train_minutes(best)} min of training.")
    return lines


ENGINE_TITLES = {"jsbsim": "JSBSim", "bluesky": "BlueSky"}
"""How the transfer section names an engine (its ``--engine`` name otherwise)."""
ENGINE_SPEEDS = {
    "jsbsim": "the J3 Cub flies no slower than 22 m/s",
    "bluesky": "BlueSky's EC135 rotorcraft flies the wargame's whole 12-35 m/s, so nothing "
               "is clipped there",
}
"""What ``--clamp-speed`` does on each engine, for the transfer section."""


def transfer_section(records: list[RunRecord]) -> list[str]:
    """Policies trained on the built-in engine, evaluated on other engines, beside their
    built-in score (records whose ``run.json`` names an ``engine`` and the ``source`` run):
    one built-in row per source, then a row per engine."""
    by_name = {r.name: r for r in records}
    moved = [r for r in records if r.run.get("engine", "acs") != "acs"]
    if not moved:
        return []
    lines, shown = [HEADER], set()
    for record in sorted(moved, key=lambda r: (r.run.get("source", ""), r.name)):
        source_name = record.run.get("source", "?")
        source = by_name.get(source_name)
        if source is not None and source_name not in shown:
            shown.add(source_name)
            lines.append(table_row(f"{source.name} on the built-in engine", source))
        lines.append(table_row(f"{source_name} on the {record.run['engine']} engine", record))
    engines = list(dict.fromkeys(r.run["engine"] for r in moved))
    titles = [ENGINE_TITLES.get(e, e) for e in engines]
    speeds = "; ".join(ENGINE_SPEEDS[e] for e in engines if e in ENGINE_SPEEDS)
    notes = []
    for r in moved:
        took = ("1000 episodes took "
                f"{r.run['eval_wall_s'] / 60:.0f} minutes of wall-clock"
                if "eval_wall_s" in r.run else "")
        how = r.run.get("eval_environment", "")
        if took or how:
            notes.append(f"- `{r.name}`: " + "; ".join(x for x in (took, how) if x) + ".")
    return [f"## Transfer: trained on the built-in engine, flown by {' and '.join(titles)}",
            "Same scenario, layouts and evaluation; only the flight model differs "
            f"(docs/engines.md, the {', '.join(engines)} engine sections). Flown with "
            "`--clamp-speed`: the policy's speeds keep their trained meaning and are clipped "
            f"into the engine's range ({speeds}).", "\n".join(lines), *notes]


def flown_group(record: RunRecord) -> str:
    """The group of a flown record: its name without the seed (``...-flown``)."""
    return record.name.rsplit("-s", 1)[0]


def _mean_of_seeds(label: str, members: list[RunRecord]) -> str:
    """A bold table row of the seed means of ``members`` (one per seed)."""
    cells = [interval_text(k, *seed_mean(members, k)) for k in METRICS]
    success = seed_mean(members, "success_rate")[0]
    return f"| **{label}, mean of {len(members)} seeds** | — | {' | '.join(cells)} | " \
        f"{success:.1%} | — |"


def flown_section(records: list[RunRecord]) -> list[str]:
    """Policies flown with other flight options than they were trained with (records whose
    ``run.json`` has a ``flight`` mapping and a ``source`` run), beside their own score, and
    the mean over the seeds of each group of them."""
    by_name = {r.name: r for r in records}
    flown = [r for r in records if r.run.get("flight")]
    if not flown:
        return []
    lines = [HEADER]
    groups: dict[str, list[RunRecord]] = defaultdict(list)
    for record in sorted(flown, key=lambda r: (r.run["agents"], flown_group(r), r.run["seed"])):
        groups[flown_group(record)].append(record)
    shown: set[str] = set()
    for group, members in groups.items():
        for record in members:
            options = ", ".join(f"`{k}={v:g}`" for k, v in record.run["flight"].items())
            source = by_name.get(record.run.get("source", ""))
            if source is not None and source.name not in shown:
                shown.add(source.name)
                lines.append(table_row(f"{source.name} as trained", source))
            lines.append(table_row(f"{record.run.get('source', '?')} flown with {options}", record))
        if len(members) > 1:
            sources = [by_name[m.run["source"]] for m in members if m.run["source"] in by_name]
            if len(sources) == len(members):
                lines.append(_mean_of_seeds(f"{flown_group(sources[0])} as trained", sources))
            lines.append(_mean_of_seeds(f"`{group}`", members))
    notes = [f"- `{r.name}`: {r.run['note']}" for r in flown if r.run.get("note")]
    return ["## Flown with another radar shield or homing than trained with",
            "The same checkpoint, the same 1000 evaluation episodes; only the agent's radar "
            "shield or terminal homing differs (agents/pilots/shield.py: `shield_version=1` "
            "is the first shield, 2 also judges the heading flown each tick and lets a path "
            "reach a target near a radar; agents/pilots/homing.py: with `homing_m=M` a UAV "
            "within M metres of its nearest unfound target flies straight at it, the shield "
            "still guarding it; `python -m study.shield_probe` reproduces a comparison in "
            "process, `acs-results --flown` these rows). Training time is the source run's.",
            "\n".join(lines), *notes]


MIN_EPISODES = 30
"""Training episodes a trainer must have finished before its curve is drawn."""


def plot_learning_curves(records: list[RunRecord], scenario: str, agents: int) -> bytes:
    """PNG of the trainers' rolling arrivals and returns against training minutes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"maddpg": "tab:blue", "mardpg": "tab:red"}
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for record in records:
        points = [p for p in record.progress   # the first few episodes are the short ones
                  if p.get("arrivals") is not None and p.get("episodes", 0) >= MIN_EPISODES]
        if not points:
            continue
        offset = record.run.get("offset_s", 0.0)
        minutes = [(offset + p["elapsed_s"]) / 60 for p in points]
        style = {"color": colours.get(record.run["algo"], "gray"), "alpha": 0.8,
                 "label": f"{ALGO_NAMES[record.run['algo']]} seed {record.run['seed']}"
                 + (" (continued)" if record.run.get("continues") else ""),
                 "linestyle": "--" if record.run.get("continues") else "-"}
        top.plot(minutes, [p["arrivals"] for p in points], **style)
        bottom.plot(minutes, [p["mean_reward"] for p in points], **style)
    top.set_ylabel("arrivals per episode\n(last 100 training episodes)")
    bottom.set_ylabel("episode return\n(mean over UAVs)")
    bottom.set_xlabel("training wall-clock, minutes (2-core machine)")
    top.set_title(f"{scenario}, {agents} UAVs: learning curves (with exploration noise)")
    top.legend(fontsize=8)
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
    return png_of(fig)


def png_of(fig: Any) -> bytes:
    """A matplotlib figure laid out, as PNG bytes (closed afterwards)."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100)
    plt.close(fig)
    return buffer.getvalue()


def episodes_figure(scenario: str, agents: int) -> str:
    """File name, under ``docs/figures/``, of a task's top-down picture of evaluation episodes
    (``python -m study.episode_pictures`` draws the 3-UAV wargame's)."""
    return f"episodes-{scenario}{agents}.png"


def episodes_parts(docs: Path, scenario: str, agents: int) -> list[str]:
    """The caption and image of the task's episode picture, if ``docs/figures`` has one."""
    name = episodes_figure(scenario, agents)
    if not (docs / "figures" / name).exists():
        return []
    return [f"### {scenario}, {agents} UAVs: evaluation episodes seen from above",
            "The first evaluation layouts (columns) flown by the radar-aware planner, the "
            "best learner and the Table-1 policy (rows): red discs are the radars' detection "
            "ranges, stars the targets (green once found), lines the UAVs' tracks from their "
            "square starts, and a red cross marks where a UAV was first detected; a few "
            "layouts are no sample (the table above gives the rates). "
            "`python -m study.episode_pictures` redraws it.",
            f"![evaluation episodes, {scenario} with {agents} UAVs](figures/{name})"]


def render(results: Path, docs: Path, intro: str, tail: str = "") -> Path:
    """Write ``docs/results.md`` and ``docs/figures/learning-*.png`` (showing the
    ``episodes-*.png`` pictures found there); returns the doc path.

    ``intro`` opens the page; ``tail`` (commentary) follows the tables, before the commands.
    """
    from study.ablation import VARIANTS
    from study.ablation_doc import ablation_parts
    from study.learned import goals, group_changes
    from study.learned_doc import is_alone, learned_parts
    from study.peers_doc import is_peer, peers_parts

    records = load_records(results)
    variants = [r for r in records if r.run.get("variant") and not is_alone(r)]
    builtin = [r for r in records if r.run.get("engine", "acs") == "acs"
               and not r.run.get("variant") and not r.run.get("flight") and not is_peer(r)]
    groups: dict[tuple[str, int], list[RunRecord]] = defaultdict(list)
    for record in builtin:
        groups[(record.run["scenario"], int(record.run["agents"]))].append(record)
    parts = [intro.strip(), *learned_parts(records, goals(), group_changes(), docs),
             "## Goals of Table 1", "\n".join(goal_lines(builtin))]
    for (scenario, agents), members in sorted(groups.items(),
                                              key=lambda g: (g[0][0] != "wargame", g[0])):
        learned = [r for r in members if r.progress]
        parts += [f"## {scenario}, {agents} UAVs", table_section(scenario, agents, members)]
        if learned:
            figure = docs / "figures" / f"learning-{scenario}{agents}.png"
            write_bytes_atomic(figure, plot_learning_curves(learned, scenario, agents))
            parts.append(f"![learning curves, {scenario} with {agents} UAVs]"
                         f"(figures/{figure.name})")
        parts += episodes_parts(docs, scenario, agents)
    parts += transfer_section(records)
    parts += flown_section(records)
    parts += ablation_parts(variants, {v.name: v.change for v in VARIANTS},
                            [r for r in records if r.run.get("flight")])
    parts += peers_parts(records)
    if tail:
        parts.append(tail.strip())
    parts.append("## Exact commands")
    parts.append("As each run was started, from its `run.json`. Flags renamed since then: "
                 "`--json` and `--save` are `--out`, `--idle-exit` is `--idle-timeout`, "
                 "the scenario files of `agents/study/scenarios/` are in `study/scenarios/`, "
                 "`python -m bench.shield_probe CHECKPOINT --save` copies are now written by "
                 "`study/flown.py` (flown runs evaluate the source with `acs-eval --flight "
                 "actor --shield ...`), "
                 "`--no-bar` is still accepted, and flight options given with `--set` "
                 "(`shield_margin_m`, `homing_m`, `action_repeat`, ...) are now flight "
                 "options beside the hyperparameters (docs/training.md).")
    for record in records:
        parts.append(f"- `{record.name}`: `{record.run['train_command']}` then "
                     f"`{record.run['eval_command']}`" if "train_command" in record.run
                     else f"- `{record.name}`: `{record.run['eval_command']}`")
    doc = docs / "results.md"
    write_bytes_atomic(doc, ("\n\n".join(parts) + "\n").encode())
    return doc
