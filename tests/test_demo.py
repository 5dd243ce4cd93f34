"""The README's main job: acs-demo runs server, agent, evaluator and recorder end to end."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from agents.pilots.shipped import shipped_policy
from apps.replay import rerun_command

pytestmark = pytest.mark.e2e  # every test here starts real processes

BIN = Path(sys.executable).parent


def test_demo_runs_the_main_job_and_leaves_a_report_and_a_recording(tmp_path: Path) -> None:
    result = subprocess.run([str(BIN / "acs-demo"), "--episodes", "2", "--out", str(tmp_path)],
                            capture_output=True, text=True, timeout=240)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    report = json.loads((tmp_path / "demo-eval.json").read_text())
    assert report["episodes"] == 2 and report["scenario"] == "wargame"
    shipped = shipped_policy("wargame", 3)
    assert f"acs-demo: flying the shipped policy {shipped} on wargame, 3 agents" in result.stdout
    assert f"| {shipped.parent.name} on wargame, 3 agents | 2 |" in result.stdout
    assert report["policy"] == {"checkpoint": str(shipped), "name": shipped.parent.name,
                                "shipped": True}
    assert (tmp_path / "demo-eval.json").stat().st_mode & 0o044  # readable by others too
    verify = subprocess.run([str(BIN / "acs-replay"), str(tmp_path / "demo.rrd"), "--verify"],
                            capture_output=True, text=True, timeout=120)
    assert verify.returncode == 0, verify.stdout + verify.stderr
    rerun = subprocess.run(rerun_command("rrd", "verify", str(tmp_path / "demo.rrd")),
                           capture_output=True, text=True, timeout=120)   # footers checked
    assert rerun.returncode == 0, rerun.stdout + rerun.stderr
    assert "write_footer=false" not in result.stderr   # Rerun's warning of a footerless file
