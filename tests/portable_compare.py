"""Comparing the portable part of the behaviour fingerprint (:mod:`behaviour_fingerprint`).

Each function returns a list of what differs (empty: equal), so a test can show all of it.
The tolerances sit far outside the spread measured across float code paths on one machine
(numpy's AVX2 against its AVX-512 kernels, torch's ``ATEN_CPU_CAPABILITY`` default/AVX2/
AVX-512, MKL's ``MKL_CBWR`` COMPATIBLE/SSE4_2/AVX2): float arrays of frames moved by at most
1.2e-12 of their largest value, losses after 12 updates by at most 2.6e-6 relative, the
Table-1 policy's actions by at most 5.0e-6; nothing discrete moved.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

FRAME_REL = 1e-9
"""Relative tolerance of a float array's L1 norm over a run."""
LOSS_REL = 1e-4
"""Relative tolerance of each update's losses."""
LOSS_ABS = 1e-6
"""Absolute tolerance of each update's losses (for losses near 0)."""
ACTION_ABS = 1e-4
"""Absolute tolerance of an action (actions lie in [-1, 1]); relative for their L1 norm."""
SUMMARY_REL = 1e-12
"""Relative tolerance of a summary's means and intervals (numbers of integer outcomes)."""
ACTION_EVERY = 100
"""Every this many frames, the Table-1 policy's actions are kept one by one."""


def _close(a: float, b: float, rel: float, abs_: float = 0.0) -> bool:
    return (math.isnan(a) and math.isnan(b)) or math.isclose(a, b, rel_tol=rel, abs_tol=abs_)


def summary_errors(name: str, now: dict[str, Any], golden: dict[str, Any]) -> list[str]:
    """An evaluation summary: every episode and every count exactly, means to
    :data:`SUMMARY_REL`."""
    if now.keys() != golden.keys():
        return [f"{name}: keys {sorted(now)} != {sorted(golden)}"]
    errors = []
    for key, value in golden.items():
        if isinstance(value, float):
            if not _close(now[key], value, SUMMARY_REL):
                errors.append(f"{name}.{key}: {now[key]!r} != {value!r}")
        elif now[key] != value:
            errors.append(f"{name}.{key} differs" if key == "per_episode"
                          else f"{name}.{key}: {now[key]!r} != {value!r}")
    return errors


def frames_errors(now: dict[str, Any], golden: dict[str, Any]) -> list[str]:
    """Portable frame summaries of every run: discrete digest equal, L1 norms close."""
    if now.keys() != golden.keys():
        return [f"frame runs {sorted(now)} != {sorted(golden)}"]
    errors = []
    for run, summary in golden.items():
        if now[run]["discrete"] != summary["discrete"]:
            errors.append(f"frames {run}: discrete content differs")
        l1, want = now[run]["float_l1"], summary["float_l1"]
        if l1.keys() != want.keys():
            errors.append(f"frames {run}: float arrays {sorted(l1)} != {sorted(want)}")
            continue
        errors += [f"frames {run}: L1 norm of {k} {l1[k]!r} != {v!r}" for k, v in want.items()
                   if not _close(l1[k], v, FRAME_REL)]
    return errors


def losses_errors(name: str, now: list[dict[str, float]],
                  golden: list[dict[str, float]]) -> list[str]:
    """Every update's losses, to :data:`LOSS_REL` (:data:`LOSS_ABS` near 0)."""
    if len(now) != len(golden) or any(a.keys() != b.keys() for a, b in zip(now, golden,
                                                                          strict=False)):
        return [f"{name}: {len(now)} updates with other losses than the {len(golden)} recorded"]
    return [f"{name} update {i}: {key} {a[key]!r} != {value!r}"
            for i, (a, b) in enumerate(zip(now, golden, strict=True)) for key, value in b.items()
            if not _close(a[key], value, LOSS_REL, LOSS_ABS)]


def actions_errors(now: dict[str, Any], golden: dict[str, Any]) -> list[str]:
    """The Table-1 policy: same checkpoint file, same ticks, actions to :data:`ACTION_ABS`."""
    errors = []
    if now["checkpoint_sha256"] != golden["checkpoint_sha256"]:
        errors.append("the Table-1 checkpoint file is not the recorded one")
    if now["ticks"] != golden["ticks"]:
        return [*errors, f"actions at ticks {now['ticks']} != {golden['ticks']}"]
    for tick, a, b in zip(golden["ticks"], now["actions"], golden["actions"], strict=True):
        worst = float(np.max(np.abs(np.asarray(a) - np.asarray(b))))
        if not worst <= ACTION_ABS:
            errors.append(f"actions at tick {tick} differ by up to {worst:.3g}")
    if not _close(now["l1"], golden["l1"], ACTION_ABS):
        errors.append(f"L1 norm of all actions {now['l1']!r} != {golden['l1']!r}")
    return errors


def portable_errors(now: dict[str, Any], golden: dict[str, Any]) -> list[str]:
    """Everything portable of a fingerprint against the golden file."""
    portable, recorded = now["portable"], golden["portable"]
    errors = frames_errors(portable["frames"], recorded["frames"])
    for algo, want in recorded["training"].items():
        got = portable["training"][algo]
        errors += losses_errors(f"{algo} losses", got["losses"], want["losses"])
        if got["checkpoint_layout"] != want["checkpoint_layout"]:
            errors.append(f"{algo}: checkpoint layout differs")
        key = f"{algo}_transitions"
        if now["training"][key] != golden["training"][key]:
            errors.append(f"{key}: {now['training'][key]} != {golden['training'][key]}")
    errors += summary_errors("greedy_wargame3", now["evaluation"]["greedy_wargame3"],
                             golden["evaluation"]["greedy_wargame3"])
    return errors + actions_errors(portable["actions"], recorded["actions"])


def kernel_differences(now: dict[str, str], golden: dict[str, str]) -> list[str]:
    """The ufunc loops numpy runs with another SIMD kernel than the golden frames were."""
    return sorted(k for k in now.keys() | golden.keys() if now.get(k) != golden.get(k))


def golden_overlap_errors(now: dict[str, Any], golden: dict[str, Any],
                          kernels: dict[str, str]) -> list[str]:
    """Before recording a portable part: where this machine can reproduce recorded values
    (greedy summary, transitions, and the frame digests unless numpy's kernels differ from
    the recorded ones), does it?"""
    errors = [f"evaluation.greedy_wargame3.{key} differs"
              for key, value in golden["evaluation"]["greedy_wargame3"].items()
              if now["evaluation"]["greedy_wargame3"].get(key) != value]
    errors += [f"training.{key} differs" for key in golden["training"]
               if key.endswith("_transitions") and now["training"][key] != golden["training"][key]]
    if not kernel_differences(kernels, golden.get("numpy_kernels", kernels)):
        errors += [f"frames.{key} differs" for key, value in golden["frames"].items()
                   if now["frames"][key] != value]
    return errors
