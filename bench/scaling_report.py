"""The report of a ``bench.scaling_bench`` run: markdown tables and a log-log plot.

:func:`format_report` renders the JSON document of a run (``run_grid``) as the pivot table
(ns per agent-step of the full tick, K by N) and the per-case table; :func:`plot_png` draws
ns per agent-step against K x N, one line per N.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

from launch.atomic import write_bytes_atomic


def _cell(stats: dict[str, float], key: str) -> str:
    """``fastest (median)`` of ``key`` (``us`` or ``ns_per_agent_step``), no decimals."""
    return f"{stats[f'min_{key}']:,.0f} ({stats[f'median_{key}']:,.0f})"


def pivot_table(doc: dict[str, Any]) -> list[str]:
    """Markdown rows K, columns N: ns per agent-step of the full tick, fastest (median)."""
    cells = {(c["worlds"], c["agents"]): c for c in doc["cases"]}
    lines = ["| K \\ N | " + " | ".join(str(n) for n in doc["agents"]) + " |",
             "|---:|" + "---:|" * len(doc["agents"])]
    for k in doc["worlds"]:
        row = [("skipped" if cells[k, n]["skipped"] else _cell(cells[k, n]["tick"],
                "ns_per_agent_step")) for n in doc["agents"]]
        lines.append(f"| {k} | " + " | ".join(row) + " |")
    return lines


def case_table(doc: dict[str, Any], timed: tuple[str, ...]) -> list[str]:
    """Markdown, one row per case: µs per call of each phase of ``timed`` (and the numpy
    engine's, when the run timed it), frame bytes, ns per agent-step of the engine and the
    full tick, agent-steps per second of the full tick."""
    phases = [*timed, *(["numpy_engine"] if doc["numpy"] else [])]
    lines = ["| K | N | K x N | " + " | ".join(f"{p} µs" for p in phases)
             + " | frame bytes | engine ns/agent-step | tick ns/agent-step | agent-steps/s |",
             "|" + "---:|" * (len(phases) + 7)]
    for c in doc["cases"]:
        head = f"| {c['worlds']} | {c['agents']} | {c['uavs']:,} | "
        if c["skipped"]:
            lines.append(head + " | ".join(["skipped"] + [""] * (len(phases) + 3)) + " |")
            continue
        ph, tick = c["phases"], c["tick"]
        lines.append(head + " | ".join(_cell(ph[p], "us") for p in phases)
                     + f" | {c['frame_bytes']:,} | {ph['engine']['min_ns_per_agent_step']:,.0f}"
                     f" | {tick['min_ns_per_agent_step']:,.0f} "
                     f"| {tick['agent_steps_per_s']:,} |")
    return lines


def format_report(doc: dict[str, Any], timed: tuple[str, ...]) -> str:
    """Both tables and the skipped cases, as markdown text; ``timed`` names the phases
    (``bench.scaling_bench.PHASES``)."""
    m = doc["machine"]
    lines = [f"Scaling, wargame in process ({doc['kernel']} kernel, {doc['budget_s']:g} s per "
             f"case): {m['cpu_count']} CPUs ({m['cpu_model']}), load average "
             f"{_loads(doc['load_average']['start'])} at start, "
             f"{_loads(doc['load_average']['end'])} at end, {doc['wall_s']:.0f} s.", "",
             "ns per agent-step of the full in-process tick (stepper + encode + decode), "
             "fastest (median):", "", *pivot_table(doc), "",
             "µs per call, fastest (median); ns per agent-step and agent-steps/s from the "
             "fastest:", "", *case_table(doc, timed)]
    if doc["skipped"]:
        lines += ["", "Skipped:"] + [f"- K={s['worlds']} N={s['agents']}: {s['reason']}"
                                     for s in doc["skipped"]]
    return "\n".join(lines)


def _loads(loads: list[float]) -> str:
    return " ".join(f"{x:.2f}" for x in loads)


def plot_png(doc: dict[str, Any]) -> bytes:
    """A log-log PNG: ns per agent-step (fastest) against K x N, one line per N for the full
    tick (solid) and the engine step (dashed)."""
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5.5), dpi=110)
    for i, n in enumerate(doc["agents"]):
        done = [c for c in doc["cases"] if c["agents"] == n and not c["skipped"]]
        if not done:
            continue
        x = [c["uavs"] for c in done]
        color = f"C{i}"
        ax.plot(x, [c["tick"]["min_ns_per_agent_step"] for c in done], "o-", color=color,
                label=f"N={n}: full tick")
        ax.plot(x, [c["phases"]["engine"]["min_ns_per_agent_step"] for c in done], "x--",
                color=color, label=f"N={n}: engine step")
    ax.set(xscale="log", yscale="log", xlabel="UAVs stepped together, K x N",
           ylabel="ns per agent-step (fastest call)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    m = doc["machine"]
    ax.set_title(f"Cost per agent-step, wargame in process ({doc['kernel']})\n"
                 f"{m['cpu_count']} CPUs, load average {_loads(doc['load_average']['start'])}"
                 f" at start, {_loads(doc['load_average']['end'])} at end", fontsize=10)
    fig.tight_layout()
    out = io.BytesIO()
    fig.savefig(out, format="png")
    plt.close(fig)
    return out.getvalue()


def write_plot(doc: dict[str, Any], path: Path) -> None:
    """Write :func:`plot_png` of ``doc`` to ``path`` atomically."""
    write_bytes_atomic(path, plot_png(doc))
