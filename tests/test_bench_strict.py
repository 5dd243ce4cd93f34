"""``acs-bench`` cannot go quiet: a measurement that cannot run fails the run, saying why.

No process and no Zenoh here: every measurement is replaced by a fake figure, except the one
under test, which runs for real against a poisoned import (``sys.modules[name] = None``
makes ``import name`` fail as if the package were not installed, without uninstalling it).
Nothing depends on how fast anything is.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import pytest

from apps import bench as acs_bench
from bench import environment, measure, trainer_bench, verdict
from bench.timing import Timed

FAKE = Timed(100, 0.1, (50.0,) * 100)
"""Every faked measurement's timing: 1,000 per second."""


def fake_trainer(algo: str, seconds: float) -> dict[str, Any]:
    """What :func:`bench.trainer_bench.trainer_throughput` returns, made up."""
    return {"updates": 10, "busy_s": 1.0, "updates_per_s": 10.0, "update_share": 0.9,
            "update_ms": 90.0, "phases_ms_per_tick": dict.fromkeys(trainer_bench.PHASES, 2.0)}


@pytest.fixture
def fakes(monkeypatch: pytest.MonkeyPatch) -> pytest.MonkeyPatch:
    """Every measurement of ``acs-bench`` faked (the real mpe2 anchor kept: it is fast)."""
    monkeypatch.setattr(measure, "frame_size", lambda: 2458)
    monkeypatch.setattr(measure, "raw_pingpong", lambda *a, **k: FAKE)
    monkeypatch.setattr(measure, "served", lambda *a, **k: FAKE)
    monkeypatch.setattr(measure, "inprocess", lambda *a, **k: (FAKE, FAKE))
    monkeypatch.setattr(measure, "vmas_spread", lambda *a, **k: (FAKE, 1))
    monkeypatch.setattr(acs_bench, "tick_phases", lambda worlds, budget: {"engine_step": 1.0})
    monkeypatch.setattr(trainer_bench, "trainer_throughput", fake_trainer)
    return monkeypatch


def poison(monkeypatch: pytest.MonkeyPatch, *modules: str) -> None:
    """Make ``import`` of each module fail, as if its package were not installed."""
    for name in modules:
        monkeypatch.setitem(sys.modules, name, None)


def run_main(tmp_path: Path, capsys: pytest.CaptureFixture[str], *flags: str
             ) -> tuple[int, dict[str, Any], str, str]:
    out = tmp_path / "bench.json"
    status = acs_bench.main(["--quick", "--seconds", "0.01", "--out", str(out), *flags])
    captured = capsys.readouterr()
    return status, json.loads(out.read_text()), captured.out, captured.err


def test_every_figure_measured_exits_0_and_records_the_environment(
        fakes: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    status, doc, out, err = run_main(tmp_path, capsys)
    assert status == verdict.EXIT_OK == doc["exit_status"], err
    assert doc["missing"] == {} and "MISSING" not in out
    assert all(doc[key] is not None for key in acs_bench.METRICS)
    assert doc["mpe2_env_steps_per_s"] > 0     # the real simple_spread_v4 ran
    assert doc["maddpg_updates_per_s"] == doc["mardpg_updates_per_s"] == 10.0
    assert doc["details"]["trainer"]["mardpg"]["update_share"] == 0.9
    assert "maddpg_update_share" in out
    assert set(doc["versions"]) >= {"python", *environment.KEY_PACKAGES}
    assert doc["versions"]["mpe2"] == doc["packages"]["mpe2"]
    assert doc["machine"]["cpu_count"] >= 1 and doc["machine"]["cpu_model"]
    assert {t["result"] for t in doc["targets"].values()} <= {"PASS", "MISS"}


def test_a_missing_anchor_fails_the_run_with_its_reason(
        fakes: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    poison(fakes, "mpe2", f"mpe2.{measure.MPE2_ENV}")
    status, doc, out, err = run_main(tmp_path, capsys)
    assert status == verdict.EXIT_ANCHOR_MISSING == doc["exit_status"]
    reason = doc["missing"]["mpe2_env_steps_per_s"]
    assert "simple_spread_v4" in reason and "mpe2" in reason
    assert doc["mpe2_env_steps_per_s"] is None
    assert doc["targets"]["lockstep > mpe2"]["result"] == "MISSING"
    assert doc["targets"]["lockstep > mpe2"]["missing"] == ["mpe2_env_steps_per_s"]
    assert "acs-bench: error: anchor mpe2_env_steps_per_s could not run" in err
    assert reason in err and "--allow-missing" in err
    row = next(line for line in out.splitlines() if line.startswith("mpe2_env_steps_per_s"))
    assert "MISSING" in row and reason in row and "null" not in out and "N/A" not in out


def test_allow_missing_reports_the_anchor_as_missing_and_exits_0(
        fakes: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    poison(fakes, "mpe2", f"mpe2.{measure.MPE2_ENV}")
    status, doc, out, err = run_main(tmp_path, capsys, "--allow-missing")
    assert status == verdict.EXIT_OK == doc["exit_status"] and doc["allow_missing"]
    assert "mpe2_env_steps_per_s" in doc["missing"]
    assert "acs-bench: warning: anchor mpe2_env_steps_per_s could not run" in err
    assert "lockstep > mpe2" in out and "MISSING (no mpe2_env_steps_per_s)" in out


def test_an_unimportable_vmas_gives_a_reason(monkeypatch: pytest.MonkeyPatch) -> None:
    poison(monkeypatch, "vmas")
    reason = measure.vmas_spread(2, 0.01)
    assert isinstance(reason, str) and "cannot import vmas" in reason


def test_the_gateways_own_failure_is_never_excused(
        fakes: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    def broken(*args: Any, **kwargs: Any) -> Timed:
        raise RuntimeError("server died")
    fakes.setattr(measure, "inprocess", broken)
    status, doc, _, err = run_main(tmp_path, capsys, "--allow-missing")
    assert status == verdict.EXIT_OWN_FAILED == doc["exit_status"]
    for key in ("inprocess_agent_steps_per_s", "inprocess_engine_agent_steps_per_s"):
        assert doc["missing"][key] == "failed: RuntimeError: server died"
    assert "acs-bench: error: measurement inprocess_agent_steps_per_s could not run" in err


@pytest.mark.parametrize(("missing", "allow", "status"), [
    ({}, False, verdict.EXIT_OK),
    ({"vmas_agent_steps_per_s": "x"}, False, verdict.EXIT_ANCHOR_MISSING),
    ({"vmas_agent_steps_per_s": "x"}, True, verdict.EXIT_OK),
    ({"raw_zenoh_roundtrips_per_s": "x"}, True, verdict.EXIT_OK),
    ({"phases_us": "x"}, True, verdict.EXIT_OWN_FAILED),
    ({"phases_us": "x", "mpe2_env_steps_per_s": "y"}, False, verdict.EXIT_OWN_FAILED),
])
def test_exit_status_rules(missing: dict[str, str], allow: bool, status: int) -> None:
    assert verdict.exit_status(missing, allow) == status


def test_mpe2_anchor_is_simple_spread_v4() -> None:
    assert measure.MPE2_ENV == "simple_spread_v4"
    assert isinstance(measure.mpe2_spread(0.01), Timed)
