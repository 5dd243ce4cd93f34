"""The main job secured end to end, and launchers passing a Zenoh config to their children."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from acs_bridge.session import free_loopback_endpoint
from apps import secure as cli

pytestmark = pytest.mark.e2e

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent
JOB_TIMEOUT_S = 240
EPISODES = 5
"""Episodes the evaluator of both main jobs waits for (compose.yaml's 20, cut for time)."""


def _project(workdir: Path) -> Path:
    """compose.yaml and its .env, as a user's checkout has them, and ``short.yaml``, an
    override that makes the evaluator stop after :data:`EPISODES` episodes."""
    workdir.mkdir()
    for name in ("compose.yaml", ".env"):
        shutil.copy(ROOT / name, workdir / name)
    (workdir / "short.yaml").write_text(json.dumps({"services": {"evaluator": {"command": [
        "acs-evaluator", "--sim", "demo", "--episodes", str(EPISODES), "--out",
        "runs/compose-eval.json"]}}}))
    return workdir


def _acs_up(workdir: Path, *files: str) -> subprocess.Popen:
    port = free_loopback_endpoint().rsplit(":", 1)[1]
    env = {k: v for k, v in os.environ.items()
           if k not in ("COMPOSE_PROFILES", "ZENOH_CONFIG")}
    flags = [x for f in files for x in ("-f", f)]
    return subprocess.Popen([str(BIN / "acs-up"), *flags, "--port", f"7447={port}", "--until",
                             "evaluator"], cwd=workdir, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


RUN_FIELDS = ("runs", "interrupted", "lost_ranges", "rejected")
"""Report fields that name a server run or count what a particular session refused."""


def evaluation(report: dict) -> dict:
    """A report without the fields that differ between two servers of the same job."""
    return {k: v for k, v in report.items() if k not in RUN_FIELDS}


def test_the_secured_main_job_evaluates_as_the_plain_one(tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    plain, secured = _project(tmp_path / "plain"), _project(tmp_path / "secured")
    monkeypatch.chdir(secured)           # acs-secure, like acs-up, runs in the project folder
    assert cli.main(["init", "secure"]) == 0
    override = secured / "secure" / cli.OVERRIDE
    schema = subprocess.run([str(BIN / "check-jsonschema"), "--builtin-schema",
                             "vendor.compose-spec", str(override)], capture_output=True,
                            text=True, timeout=120)
    assert schema.returncode == 0, schema.stdout + schema.stderr
    jobs = {"plain": _acs_up(plain, "compose.yaml", "short.yaml"),
            "secured": _acs_up(secured, "compose.yaml", "secure/compose.secure.yaml",
                               "short.yaml")}
    outputs = {name: job.communicate(timeout=JOB_TIMEOUT_S)[0] for name, job in jobs.items()}
    for name, job in jobs.items():
        assert job.returncode == 0, f"{name}: {outputs[name][-4000:]}"
    assert "--listen tls/127.0.0.1:" in outputs["secured"]   # acs-up: loopback, over TLS
    assert "--zenoh-config secure/server/zenoh.json5" in outputs["secured"]
    assert "server is healthy" in outputs["secured"]
    reports = {name: json.loads((folder / "runs" / "compose-eval.json").read_text())
               for name, folder in (("plain", plain), ("secured", secured))}
    assert reports["secured"]["episodes"] == EPISODES
    assert reports["secured"]["lost_frames"] == 0     # history refills episode 0 when allowed
    assert evaluation(reports["secured"]) == evaluation(reports["plain"])
    assert (secured / "runs" / "compose.rrd").stat().st_size > 0


def test_a_launcher_gives_its_zenoh_config_to_every_child(tmp_path: Path) -> None:
    """One user/password for the whole job: a child without the file could not connect."""
    users = tmp_path / "users.txt"
    users.write_text("job:s3cret\n")
    config = tmp_path / "job.json5"
    config.write_text(json.dumps({"transport": {"auth": {"usrpwd": {
        "user": "job", "password": "s3cret", "dictionary_file": str(users)}}}}))
    env = {k: v for k, v in os.environ.items() if k != "ZENOH_CONFIG"}
    result = subprocess.run([sys.executable, "-m", "apps.demo", "--episodes", "1",
                             "--policy", "greedy", "--out", str(tmp_path / "runs"),
                             "--zenoh-config", str(config)], capture_output=True, text=True,
                            timeout=JOB_TIMEOUT_S, env=env)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert json.loads((tmp_path / "runs" / "demo-eval.json").read_text())["episodes"] == 1
    assert (tmp_path / "runs" / "demo.rrd").stat().st_size > 0


def test_the_secure_benchmark_measures_all_three_links(tmp_path: Path) -> None:
    from bench import secure_bench
    out = tmp_path / "secure.json"
    assert secure_bench.main(["--seconds", "0.2", "--rounds", "1", "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert set(doc["variants"]) == {"plain", "tls", "secured"}
    assert all(v["steps_per_s"] > 0 for v in doc["variants"].values())


def test_the_secured_main_job_flies_the_agents_acs_secure_named(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    secured = _project(tmp_path / "named")
    monkeypatch.chdir(secured)
    assert cli.main(["init", "secure", "--agent", "alpha=uav_0,uav_1",
                     "--agent", "bravo=uav_2"]) == 0
    job = _acs_up(secured, "compose.yaml", "secure/compose.secure.yaml", "short.yaml")
    output = job.communicate(timeout=JOB_TIMEOUT_S)[0]
    assert job.returncode == 0, output[-4000:]
    assert "--assign alpha=uav_0,uav_1 --assign bravo=uav_2" in output
    for agent, uavs in (("alpha", "['uav_0', 'uav_1']"), ("bravo", "['uav_2']")):
        assert f"agent {agent!r} commands {uavs}" in output, output[-4000:]
    assert "not_assigned" not in output and "malformed" not in output
    report = json.loads((secured / "runs" / "compose-eval.json").read_text())
    assert report["episodes"] == EPISODES and report["complete"]
