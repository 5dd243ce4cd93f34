"""Behaviour is bit-identical to the golden fingerprint recorded before an earlier restructuring."""

from __future__ import annotations

import json

import pytest
from behaviour_fingerprint import GOLDEN, cpu_model, fingerprint


def test_behaviour_matches_the_golden_fingerprint() -> None:
    golden = json.loads(GOLDEN.read_text())
    if golden.pop("cpu") != cpu_model():
        pytest.skip(f"golden values were taken on another CPU ({cpu_model()!r} here)")
    now = fingerprint()
    for part in ("frames", "training", "evaluation"):
        assert now[part] == golden[part], f"{part} differ from the golden fingerprint"
