"""``acs-viz`` files end with an RRD footer that ``rerun rrd verify`` accepts unless
``--no-footer``; both kinds read back; ``acs-replay --verify`` fails on a file that is not a
recording or is corrupt in any of five ways, and ``--summary`` says so without a traceback."""

from __future__ import annotations

import os
import subprocess
import sys
import warnings
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from support import DEADLINE_S

from acs_bridge.local import LocalBackend
from agents.viz import paths
from agents.viz.analytics import disabled_env
from agents.viz.logger import RerunLogger
from agents.viz.readback import read_recording
from agents.viz.recorder import Recorder
from apps.replay import rerun_command, viewer_command
from apps.viz import build_parser, open_recording
from launch.atomic import partial_path, replace_atomic
from sim_server.config import load_scenario
from sim_server.engine import AcsEngine

TICKS = 30


def record(folder: Path, *flags: str) -> Path:
    """A recording of ``TICKS`` steps of one world, written as ``acs-viz flags`` writes it."""
    with LocalBackend(AcsEngine(load_scenario("wargame", agents=3))) as backend:
        frames = [backend.reset(seed=1)]
        velocity = np.full((1, 3), 20.0)
        direction = np.tile([1.0, 0.0, 0.0], (1, 3, 1))
        frames += [backend.step(velocity, direction) for _ in range(TICKS)]
        info = backend.info
    save = folder / f"rec{'-'.join(flags)}.rrd"
    args = build_parser().parse_args(["--out", str(save), *flags])
    rec, _ = open_recording(args, SimpleNamespace(sim="footer", info=info))
    recorder = Recorder(info, RerunLogger(rec))
    recorder.ingest(frames)
    recorder.close()
    return replace_atomic(partial_path(save), save)


def verify(path: Path, *options: str, env: dict[str, str]) -> int:
    """Exit status of ``rerun rrd verify options path``."""
    return subprocess.run(rerun_command("rrd", "verify", *options, str(path)), env=env,
                          capture_output=True, timeout=DEADLINE_S).returncode


def replay_verify(path: Path) -> int:
    """Exit status of ``acs-replay path --verify``."""
    return subprocess.run([sys.executable, "-m", "apps.replay", str(path), "--verify"],
                          capture_output=True, timeout=DEADLINE_S).returncode


@pytest.fixture
def env(tmp_path: Path) -> dict[str, str]:
    return dict(disabled_env(tmp_path / "rerun", dict(os.environ)))


def test_by_default_the_file_ends_with_a_footer_rerun_verifies(tmp_path: Path,
                                                                env: dict[str, str]) -> None:
    path = record(tmp_path)
    assert verify(path, env=env) == 0                        # footers checked, as by default
    assert replay_verify(path) == 0
    with warnings.catch_warnings():
        warnings.simplefilter("error")                        # no "no footer" warning
        recording = read_recording(path)
    ticks = {t for t, _ in recording.entities[f"/{paths.uav(0)}"].rows["Points3D:positions"]}
    assert ticks == set(range(TICKS + 1))


def test_without_a_footer_the_file_still_reads_and_verifies_leniently(
        tmp_path: Path, env: dict[str, str]) -> None:
    path = record(tmp_path, "--no-footer")
    assert verify(path, env=env) != 0                        # footers checked: none there
    assert verify(path, "--check-footers", "false", env=env) == 0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        recording = read_recording(path)
    assert f"/{paths.uav(0)}" in recording.entities


def test_replay_verify_fails_on_a_file_that_is_not_a_recording(tmp_path: Path) -> None:
    bad = tmp_path / "bad.rrd"
    bad.write_bytes(b"RRF2" + bytes(range(200)))
    assert replay_verify(bad) != 0


def test_replay_summary_of_a_file_that_is_not_a_recording_says_so(tmp_path: Path) -> None:
    bad = tmp_path / "notes.rrd"
    bad.write_text("# not a recording\n")
    done = subprocess.run([sys.executable, "-m", "apps.replay", str(bad), "--summary"],
                          capture_output=True, text=True, timeout=DEADLINE_S)
    assert done.returncode == 1
    assert "is not a Rerun recording" in done.stderr and "Traceback" not in done.stderr


def test_the_viewer_listens_on_loopback_only() -> None:
    for web in (False, True):
        command = viewer_command(["a.rrd", "a.2.rrd"], web)
        assert command[command.index("--bind") + 1] == "127.0.0.1"
        assert command[-2:] == ["a.rrd", "a.2.rrd"] and ("--web-viewer" in command) == web


def corruptions(data: bytes) -> dict[str, bytes]:
    """What a crash, a disk or a second writer can do to a recording."""
    n = len(data)   # (a flipped byte is not here: RRD has no checksum, so one inside a value
    return {"cut in half": data[: n // 2],   # can be undetectable; it passed one CI run)
            "a zeroed block": data[: n // 2] + bytes(1000) + data[n // 2 + 1000:],
            "its start written again in the middle": data[: n // 2] + data[: n // 3]
            + data[n // 2:],
            "another writer's tail after it": data + data[n // 2:],
            "bytes inserted before the footer": data[: n - 100] + bytes(64) + data[n - 100:]}


def test_replay_verify_fails_on_every_kind_of_corruption(tmp_path: Path) -> None:
    data = record(tmp_path).read_bytes()
    passed = []
    for name, corrupt in corruptions(data).items():
        bad = tmp_path / f"{name.replace(' ', '-')}.rrd"
        bad.write_bytes(corrupt)
        if replay_verify(bad) == 0:
            passed.append(name)
    assert not passed, f"acs-replay --verify passed recordings with {passed}"
