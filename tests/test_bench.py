"""``acs-bench`` at a tiny size: every figure is measured, bad flags are refused clearly.

No assertion here depends on how fast anything is; only that the figures exist. The
installation (``scripts/setup.sh``: the ``bench`` extra included) has every anchor, so the
run must exit 0 with nothing missing; tests/test_bench_strict.py covers a missing anchor.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from apps.bench import METRICS
from bench.trainer_bench import ALGOS

pytestmark = pytest.mark.e2e  # every test here starts real processes

RUN_TIMEOUT_S = 240


def bench_command() -> list[str]:
    """The installed console script, or the module when the script is not on disk."""
    script = Path(sys.executable).with_name("acs-bench")
    return [str(script)] if script.exists() else [sys.executable, "-m", "apps.bench"]


def run_bench(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*bench_command(), *args], capture_output=True, text=True,
                          timeout=RUN_TIMEOUT_S, check=False)


def test_quick_run_reports_every_figure(tmp_path: Path) -> None:
    out = tmp_path / "bench.json"
    proc = run_bench("--quick", "--cpus", "same", "--out", str(out))
    doc = json.loads(out.read_text())
    assert proc.returncode == 0, (doc.get("missing"), proc.stderr[-4000:])
    assert doc["missing"] == {} and doc["exit_status"] == 0
    for key in METRICS:
        value = doc[key]
        assert isinstance(value, int | float) and math.isfinite(value) and value > 0, key
    for name, target in doc["targets"].items():
        assert target["result"] in ("PASS", "MISS"), name
    assert set(doc["ratios"]) == {"lockstep_over_raw", "lockstep_over_mpe2", "batched_over_vmas"}
    assert doc["details"]["frame_bytes"] > 0 and doc["details"]["cpus"] == "same"
    assert set(doc["details"]["phases_us"]) >= {"1"}
    for algo in ALGOS:
        trainer = doc["details"]["trainer"][algo]
        assert trainer["updates"] >= 1 and 0 < trainer["update_share"] <= 1, algo
    assert doc["versions"]["mpe2"] != "not installed" and doc["machine"]["cpu_model"]
    assert "lockstep >= 0.9 x raw" in proc.stdout and "MISSING" not in proc.stdout
    assert not list(tmp_path.glob(".*.tmp")), "the temporary JSON file was left behind"


@pytest.mark.parametrize(("flags", "message"), [
    (("--seconds", "0"), "--seconds"),
    (("--seconds", "nan"), "--seconds"),
    (("--worlds", "0"), "--worlds"),
    (("--worlds", "many"), "--worlds"),
    (("--out", "/nonexistent-folder/bench.json"), "does not exist"),
    (("--frobnicate",), "unrecognized arguments"),
    (("--cpus", "all"), "--cpus"),
])
def test_bad_flags_are_refused(flags: tuple[str, ...], message: str) -> None:
    proc = run_bench(*flags)
    assert proc.returncode == 2
    assert message in proc.stderr
