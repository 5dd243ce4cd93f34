"""What one ``acs-bench`` run concludes: ratios, targets, what is missing, and the exit status.

A figure that could not be measured is never silently ``null``: it is listed in the report's
``missing`` map with its reason, printed as ``MISSING``, and it decides the exit status.
Two kinds are told apart. The gateway's own measurements (lockstep, batched, in process,
phases, trainer) failing means the gateway is broken: always :data:`EXIT_OWN_FAILED`. An
*anchor* (a baseline the gateway is compared against: the bare Zenoh ping-pong, mpe2, VMAS)
failing means the comparison cannot be made: :data:`EXIT_ANCHOR_MISSING`, unless the run
allows missing anchors (``--allow-missing``), when it is reported and the run succeeds.
A target missed (MISS) is a measured result, never an error.
"""

from __future__ import annotations

from typing import Any

ANCHORS = ("raw_zenoh_roundtrips_per_s", "mpe2_env_steps_per_s", "vmas_agent_steps_per_s")
"""Baselines that are not the gateway's code; ``--allow-missing`` may excuse these only."""
EXIT_OK = 0
"""Every figure measured (whatever the targets say), or only allowed anchors missing."""
EXIT_OWN_FAILED = 1
"""A measurement of the gateway itself failed (never excused)."""
EXIT_ANCHOR_MISSING = 3
"""An anchor could not run and ``--allow-missing`` was not given."""

RATIOS = {"lockstep_over_raw": ("lockstep_steps_per_s", "raw_zenoh_roundtrips_per_s"),
          "lockstep_over_mpe2": ("lockstep_steps_per_s", "mpe2_env_steps_per_s"),
          "batched_over_vmas": ("batched_agent_steps_per_s", "vmas_agent_steps_per_s")}
"""Ratio name -> (numerator figure, denominator figure)."""
TARGETS = (("lockstep >= 0.9 x raw", "lockstep_over_raw", 0.9, False),
           ("lockstep > mpe2", "lockstep_over_mpe2", 1.0, True),
           ("batched >= 5e6 agent-steps/s", "batched_agent_steps_per_s", 5e6, False),
           ("batched >= 4 x vmas", "batched_over_vmas", 4.0, False))
"""(name, ratio or figure judged, goal, strictly above) of each speed target."""


def ratios(figures: dict[str, float | None]) -> dict[str, float | None]:
    """Every ratio of :data:`RATIOS`, None where a figure is missing."""
    out: dict[str, float | None] = {}
    for name, (top, bottom) in RATIOS.items():
        a, b = figures.get(top), figures.get(bottom)
        out[name] = a / b if a is not None and b else None
    return out


def _inputs(measure: str) -> tuple[str, ...]:
    """The figures a target's value comes from."""
    return RATIOS.get(measure, (measure,))


def targets(figures: dict[str, float | None]) -> dict[str, dict[str, Any]]:
    """PASS/MISS of each target, or MISSING naming the figures it lacks."""
    values = {**figures, **ratios(figures)}
    out: dict[str, dict[str, Any]] = {}
    for name, measure, goal, strict in TARGETS:
        value = values[measure]
        entry: dict[str, Any] = {"value": value, "goal": goal}
        if value is None:
            entry["result"] = "MISSING"
            entry["missing"] = [k for k in _inputs(measure) if figures.get(k) is None]
        else:
            entry["result"] = "PASS" if (value > goal if strict else value >= goal) else "MISS"
        out[name] = entry
    return out


def exit_status(missing: dict[str, str], allow_missing: bool) -> int:
    """The exit status of a run with these missing measurements (see the module doc)."""
    if any(key not in ANCHORS for key in missing):
        return EXIT_OWN_FAILED
    if missing and not allow_missing:
        return EXIT_ANCHOR_MISSING
    return EXIT_OK


def complaints(missing: dict[str, str], allow_missing: bool) -> list[str]:
    """One stderr line per missing measurement: an error, or a warning when excused."""
    lines = []
    for key, reason in missing.items():
        excused = allow_missing and key in ANCHORS
        kind = "warning" if excused else "error"
        what = "anchor" if key in ANCHORS else "measurement"
        hint = (" (MISSING, allowed by --allow-missing)" if excused
                else " (--allow-missing would report it and go on)" if key in ANCHORS else "")
        lines.append(f"acs-bench: {kind}: {what} {key} could not run: {reason}{hint}")
    return lines
