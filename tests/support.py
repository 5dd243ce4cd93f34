"""Helpers shared by test modules: frame trajectories and comparisons, child processes.

Fixtures live in ``conftest.py``; this module holds the plain functions and classes.
"""

from __future__ import annotations

import socket
import sys
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from acs_bridge.client import Client, GatewayError
from acs_bridge.local import LocalBackend
from acs_bridge.messages import Frame
from launch.procs import LINE_DEADLINE_S, Child

DEADLINE_S = LINE_DEADLINE_S
"""Deadline of a child process's awaited line or exit."""

TINY_TRAINING = ["--set", "batch_size=64", "--set", "warmup_steps=100", "--set",
                 "buffer_size=2000", "--worlds", "4", "--agents", "3", "--publish-every", "5",
                 "--no-bar"]
"""``acs-train`` flags of a tiny run that checks the plumbing, not the learning."""


def train_command(*args: str) -> list[str]:
    """Command line of a tiny ``acs-train`` run with extra ``args``."""
    return [sys.executable, "-m", "apps.train", *TINY_TRAINING, *args]


def commands(n_worlds: int, n_uavs: int, steps: int, v_min: float = 12.0,
             v_max: float = 35.0) -> list[tuple[np.ndarray, np.ndarray]]:
    """A fixed sequence of random speeds in [v_min, v_max] and un-normalised 3-D directions."""
    rng = np.random.default_rng(123)
    return [(rng.uniform(v_min, v_max, (n_worlds, n_uavs)),
             rng.normal(size=(n_worlds, n_uavs, 3))) for _ in range(steps)]


def trajectory(backend: LocalBackend | Client, seed: int,
               sequence: list[tuple[np.ndarray, np.ndarray]],
               refuse_at: int | None = None) -> list[Frame]:
    """Reset with ``seed`` and apply ``sequence``; before step ``refuse_at`` a bad command."""
    frames = [backend.reset(seed)]
    for i, (velocity, direction) in enumerate(sequence):
        if i == refuse_at:
            with pytest.raises(GatewayError, match="bad_value"):
                backend.step(velocity + 100.0, direction)
        frames.append(backend.step(velocity, direction))
    return frames


def arrays(frame: Frame) -> dict[str, np.ndarray]:
    """Every array of a frame by a dotted name: state, every entity's truth, applied commands."""
    s = frame.state
    out = {name: getattr(s, name) for name in ("obs", "reward", "terminated", "truncated",
                                               "episode", "episode_step", "reset")}
    for group in ("uav", "radar", "target"):
        out.update({f"{group}.{key}": value for key, value in getattr(s, group).items()})
    for name in ("applied_velocity", "applied_direction", "applied_source"):
        if getattr(frame, name) is not None:
            out[name] = getattr(frame, name)
    return out


def assert_identical(a: list[Frame], b: list[Frame]) -> None:
    """Frames equal bit for bit: same dtypes, shapes and bytes, same events."""
    assert len(a) == len(b)
    for fa, fb in zip(a, b, strict=True):
        assert (fa.sim, fa.tick, fa.time_s) == (fb.sim, fb.tick, fb.time_s)
        xa, xb = arrays(fa), arrays(fb)
        assert xa.keys() == xb.keys()
        for key, value in xa.items():
            other = np.asarray(xb[key])
            value = np.asarray(value)
            assert (value.dtype, value.shape) == (other.dtype, other.shape), key
            assert value.tobytes() == other.tobytes(), f"tick {fa.tick}: {key} differs"
        assert fa.state.events == fb.state.events, f"tick {fa.tick}: events differ"


def Proc(*args: str) -> Child:  # noqa: N802 - reads as the class it returns
    """``python args...`` as a :class:`launch.procs.Child` collecting its stderr lines."""
    return Child([sys.executable, *args], stream="stderr")


def viz_args(sim: str, endpoint: str, save: Path, *extra: str) -> list[str]:
    """Command line of ``acs-viz`` (as a module, so no console script on PATH is needed)."""
    return ["-m", "apps.viz", "--sim", sim, "--connect", endpoint, "--out", str(save),
            "--nice", "0", *extra]


def free_port() -> int:
    """A free loopback TCP port (for an HTTP endpoint)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def scrape(port: int) -> dict[str, float]:
    """Every sample of the Prometheus endpoint on ``port``, ``name{labels}`` -> value."""
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/metrics", timeout=10) as reply:
        assert reply.headers["Content-Type"].startswith("text/plain; version=0.0.4")
        text = reply.read().decode()
    samples = {}
    for line in text.splitlines():
        if line and not line.startswith("#"):
            name, value = line.rsplit(" ", 1)
            samples[name] = float(value)
    return samples
