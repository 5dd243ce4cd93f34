"""Behaviour matches the golden fingerprint recorded before the modules were reorganised.

The portable part (discrete frame content, float norms, losses, checkpoint layout, the
greedy evaluation, the Table-1 policy's checkpoint and open-loop actions) is compared on
every CPU. What is bit for bit only on some machines is compared there and skipped elsewhere,
saying why (:mod:`behaviour_fingerprint` has the measurements): the frame digests where numpy
runs the float kernels they were taken with, the learner digests and the Table-1 policy's
closed-loop episodes on the CPU model recorded.
"""

from __future__ import annotations

import json
from typing import Any

import pytest
from behaviour_fingerprint import GOLDEN, cpu_model, fingerprint, numpy_kernels
from portable_compare import kernel_differences, portable_errors


@pytest.fixture(scope="module")
def golden() -> dict[str, Any]:
    """The golden file."""
    return json.loads(GOLDEN.read_text())


@pytest.fixture(scope="module")
def now() -> dict[str, Any]:
    """The fingerprint of the code as it is (computed once for the module)."""
    return fingerprint()


def test_the_portable_part_matches_on_any_cpu(now: dict[str, Any],
                                              golden: dict[str, Any]) -> None:
    assert portable_errors(now, golden) == []


def test_frames_match_bit_for_bit_where_numpy_runs_the_recorded_kernels(
        now: dict[str, Any], golden: dict[str, Any]) -> None:
    differ = kernel_differences(numpy_kernels(), golden["numpy_kernels"])
    if differ:
        pytest.skip(f"frame digests not compared: numpy runs {len(differ)} float ufunc loops "
                    f"({', '.join(differ[:3])}...) with other SIMD kernels than the recorded "
                    "ones, which round positions differently in the last bit")
    assert now["frames"] == golden["frames"]


def test_learners_and_table_1_episodes_match_bit_for_bit_on_the_recorded_cpu(
        now: dict[str, Any], golden: dict[str, Any]) -> None:
    if cpu_model() != golden["cpu"]:
        pytest.skip(f"learner digests and the Table-1 policy's episodes not compared: they were "
                    f"taken on {golden['cpu']!r}, this is {cpu_model()!r}, and torch's float32 "
                    "kernels round differently per CPU (closed-loop episodes then diverge)")
    for part in ("training", "evaluation"):   # the entries recorded there (fast-MARDPG's
        # bit-exact ones were dropped when its critic changed: they can only be taken there)
        assert {k: now[part][k] for k in golden[part]} == golden[part], (
            f"{part} differ from the golden fingerprint")
