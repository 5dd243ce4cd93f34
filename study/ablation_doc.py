"""The ablation's sections of ``docs/results.md``: the goals, the rows, the full runs.

Reads the :class:`~study.results_doc.RunRecord` of every variant run
(:mod:`study.ablation`: ``run.json`` names a ``variant``); nothing here trains.
Each row shows the budget and what the trainer did in it (ticks, transitions stored,
updates; from the last progress line), since on a shared 2-core machine minutes alone do
not say how much learning a run got.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence

from study.results_doc import (
    METRICS,
    RunRecord,
    flown_group,
    interval_text,
    report_cell,
    seed_mean,
)

GOALS = {3: (0.80, 429.0, 2.9), 4: (0.70, 612.0, 3.8)}
"""The goals per UAV count: (success rate, steps, arrivals per episode)."""

HEADER = ("| variant | change | seed | training (min) | ticks | updates | eval episodes | "
          "steps per episode | arrivals per episode | UAVs detected per episode | success |\n"
          "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
"""Columns of the ablation tables."""


def _trained(record: RunRecord) -> tuple[str, str]:
    """(ticks, updates) of the run's last progress line."""
    last = record.progress[-1] if record.progress else {}
    return str(last.get("ticks", "—")), str(last.get("updates", "—"))


def _row(record: RunRecord, change: str) -> str:
    r, (ticks, updates) = record.report, _trained(record)
    wall = record.run.get("train_wall_s")
    return (f"| `{record.run['variant']}` | {change} | {record.run['seed']} | "
            f"{'—' if wall is None else f'{wall / 60:.1f}'} | {ticks} | {updates} | "
            f"{r['episodes']} | {report_cell(r, 'steps_per_episode')} | "
            f"{report_cell(r, 'arrivals_per_episode')} | "
            f"{report_cell(r, 'detections_per_episode')} | "
            f"{r['success_rate']:.1%} |")


def _mean_row(records: list[RunRecord], label: str) -> str:
    cells = [interval_text(k, *seed_mean(records, k)) for k in METRICS[:3]]
    success = seed_mean(records, "success_rate")[0]
    return f"| **{label}** | mean of {len(records)} seeds | — | — | — | — | — | " \
        f"{' | '.join(cells)} | {success:.1%} |"


def _full_groups(records: list[RunRecord]) -> dict[tuple[int, str], list[RunRecord]]:
    """The full runs by (agents, variant), seeds in order."""
    groups: dict[tuple[int, str], list[RunRecord]] = defaultdict(list)
    for record in sorted(records, key=lambda r: r.run["seed"]):
        if record.run["variant"].endswith("-full"):
            groups[(int(record.run["agents"]), record.run["variant"])].append(record)
    return groups


SEEDS_ASKED = 3
"""Seeds each goal is judged on."""


def _best(groups: dict[str, list[RunRecord]]) -> tuple[str, list[RunRecord], dict[str, float]]:
    """The group with the best mean success, and its seed means."""
    name, full = max(groups.items(), key=lambda g: seed_mean(g[1], "success_rate")[0])
    return name, full, {k: seed_mean(full, k)[0] for k in ("success_rate", "steps_per_episode",
                                                            "arrivals_per_episode")}


def _said(name: str, full: list[RunRecord], got: dict[str, float]) -> str:
    kind = "flown group" if name.endswith("-flown") else "variant"
    return (f"{kind} `{name}`, mean of {len(full)} seed(s): {got['success_rate']:.1%} success, "
            f"{got['steps_per_episode']:.1f} steps, {got['arrivals_per_episode']:.2f} arrivals")


def goal_lines(records: list[RunRecord], flown: Sequence[RunRecord] = ()) -> list[str]:
    """One line per goal, judged on the means over the seeds of each full variant
    and each group of ``flown`` records (a trained policy flown with other flight options):
    the group with the best mean success is named; a goal is reached only by a group of
    :data:`SEEDS_ASKED` seeds whose means reach all three figures, and the best such group
    (else the best of :data:`SEEDS_ASKED` seeds) is named too when it is not that one."""
    groups, lines = _full_groups(records), []
    for record in sorted(flown, key=lambda r: r.run["seed"]):
        groups.setdefault((int(record.run["agents"]), flown_group(record)), []).append(record)
    for agents, (success, steps, arrivals) in GOALS.items():
        head = (f"- wargame, {agents} UAVs, goal success >= {success:.0%}, <= {steps:.0f} "
                f"steps, >= {arrivals} arrivals")
        mine = {v: m for (a, v), m in groups.items() if a == agents}
        if not mine:
            lines.append(f"{head}: no full run recorded.")
            continue
        name, full, got = _best(mine)
        seeded = {v: m for v, m in mine.items() if len(m) >= SEEDS_ASKED}
        meeting = {v: m for v, m in seeded.items()
                   if _meets(_best({v: m})[2], success, steps, arrivals)}
        verdict = "reached" if meeting else "not reached"
        line = f"{head}: **{verdict}** — best {_said(name, full, got)}"
        if meeting and name not in meeting:
            line += f"; best of the {SEEDS_ASKED}-seed groups that reach it: " \
                    f"{_said(*_best(meeting))}"
        elif seeded and name not in seeded:
            line += f"; best with {SEEDS_ASKED} seeds: {_said(*_best(seeded))}"
        lines.append(line + ".")
    return lines


def _meets(got: dict[str, float], success: float, steps: float, arrivals: float) -> bool:
    """Whether seed means ``got`` reach a goal of success, steps and arrivals."""
    return (got["success_rate"] >= success and got["steps_per_episode"] <= steps
            and got["arrivals_per_episode"] >= arrivals)


def ablation_parts(records: list[RunRecord], changes: dict[str, str],
                   flown: Sequence[RunRecord] = ()) -> list[str]:
    """Markdown blocks: the goals, the screening rows, the full runs per UAV count.

    ``changes`` maps a variant name to what it changes (``study.ablation.VARIANTS``);
    ``flown`` records take part in the goals (their table is ``flown_section``'s).
    """
    if not records and not flown:
        return []
    screen = [r for r in records if not r.run["variant"].endswith("-full")]
    full: dict[int, list[str]] = defaultdict(list)
    for agents, name in (groups := _full_groups(records)):
        full[agents].append(name)
    order = list(changes)
    screen.sort(key=lambda r: (r.run["agents"], order.index(r.run["variant"])
                               if r.run["variant"] in order else len(order)))
    parts = ["## Learned policies that avoid the radars", "### Goals",
             "\n".join(goal_lines(records, flown))]
    if screen:
        parts += ["### Ablation (screening: one change at a time, same budget, seed 0)",
                  "\n".join([HEADER, *(_row(r, changes.get(r.run["variant"], ""))
                                       for r in screen)])]
        notes = [f"- `{r.run['variant']}`: trained {r.run['load']}." for r in screen
                 if r.run.get("load")]
        if notes:
            parts.append("\n".join(notes))
    for agents, names in sorted(full.items()):
        rows = []
        for name in names:
            members = groups[(agents, name)]
            rows += [_row(r, changes.get(name.removesuffix("-full"), "")) for r in members]
            if len(members) > 1:
                rows.append(_mean_row(members, name))
        parts += [f"### Full runs, wargame with {agents} UAVs", "\n".join([HEADER, *rows])]
        loads = sorted({r.run["load"] for name in names for r in groups[(agents, name)]
                        if r.run.get("load")})
        if loads:
            parts.append("Trained " + "; ".join(loads) + ".")
    return parts
