"""The measurements of ``acs-bench``: each returns a :class:`~bench.timing.Timed` or a reason.

Over Zenoh, the server (or the pong side) always runs in a child process that this module
starts on a fresh loopback port and always stops again.
"""

from __future__ import annotations

import importlib
import subprocess
from dataclasses import dataclass, field
from importlib import metadata

import numpy as np

from acs_bridge.client import Client
from acs_bridge.messages import Command
from acs_bridge.session import free_loopback_endpoint
from acs_bridge.stepper import Stepper
from acs_bridge.zenoh_config import ZenohOptions
from bench.pingpong import Pinger
from bench.placement import placed
from bench.timing import Timed, run_for
from launch.procs import check_alive, module, running
from launch.stack import ServerSpec, Stack
from sim_server.config import load_scenario
from sim_server.engine import AcsEngine
from sim_server.tuning import LARGE_BATCH_UAVS, keep_freed_memory

SCENARIO = "wargame"
"""The scenario every gateway measurement runs."""
AGENTS = 4
"""UAVs per world (the 4-UAV wargame)."""
SPEED = 20.0
"""The fixed command: this speed, m/s ..."""
HEADING = (1.0, 0.0, 0.0)
"""... in this ENU direction (due east)."""
SEED = 0
"""Reset seed of every measurement."""
STARTUP_TIMEOUT_S = 120.0
"""How long a child server may take to answer (resetting 1024 worlds takes a while)."""
STEP_TIMEOUT_S = 20.0
"""How long one lockstep tick may take once the server runs."""


@dataclass(frozen=True)
class Link:
    """How a measurement's server (or pong side) and its client reach each other."""

    protocol: str = "tcp"
    """Protocol of the loopback endpoint: ``tcp`` or ``tls``."""
    server: ZenohOptions = field(default_factory=ZenohOptions)
    """Zenoh options of the server (router) process."""
    client: ZenohOptions = field(default_factory=ZenohOptions)
    """Zenoh options of the measuring client."""
    reset: bool = True
    """Whether the client resets first; an identity that may not reset (a secured agent)
    steps on from the server's start-up reset, which used the same seed."""


PLAIN = Link()
"""The gateway's defaults: plain TCP, no Zenoh config."""


def fixed_command(worlds: int, agents: int = AGENTS) -> tuple[np.ndarray, np.ndarray]:
    """The benchmark's fixed command: (K, N) float32 speeds and (K, N, 3) float32 directions."""
    velocity = np.full((worlds, agents), SPEED, dtype=np.float32)
    direction = np.broadcast_to(np.asarray(HEADING, np.float32), (worlds, agents, 3)).copy()
    return velocity, direction


def wargame_stepper(worlds: int, agents: int = AGENTS) -> Stepper:
    """A stepper over the wargame with ``worlds`` worlds of ``agents`` UAVs, reset with
    :data:`SEED`.

    Large batches get the same allocator tuning as ``acs-server`` gives them.
    """
    if worlds * agents >= LARGE_BATCH_UAVS:
        keep_freed_memory()
    engine = AcsEngine(load_scenario(SCENARIO, agents=agents), n_worlds=worlds)
    stepper = Stepper(engine, "bench")
    stepper.reset(SEED)
    return stepper


def frame_size(worlds: int = 1) -> int:
    """Bytes of a real ``worlds``-world 4-UAV wargame frame (after one step with the fixed
    command)."""
    stepper = wargame_stepper(worlds)
    velocity, direction = fixed_command(worlds)
    frame = stepper.step(Command("bench", 0, stepper.engine.info.agents, velocity, direction))
    return len(frame.to_bytes())


def raw_pingpong(size: int, seconds: float, pattern: str = "fifo", link: Link = PLAIN,
                 placement: str = "any") -> Timed:
    """Round trips of ``size``-byte payloads between two processes (router + client sessions),
    placed on the CPUs as :mod:`bench.placement` says."""
    endpoint = free_loopback_endpoint(link.protocol)
    with placed(placement) as where:
        where.pin_server()
        with running(module("bench.pingpong", "--listen", endpoint, "--pattern", pattern,
                            *link.server.argv()), stdout=subprocess.DEVNULL) as proc:
            where.pin_client()
            return _pingpong(proc, endpoint, size, seconds, pattern, link)


def _pingpong(proc: subprocess.Popen, endpoint: str, size: int, seconds: float, pattern: str,
              link: Link) -> Timed:
    """The timed round trips against a running pong child."""
    pinger = Pinger(endpoint, size, pattern=pattern, timeout_s=STARTUP_TIMEOUT_S,
                    options=link.client)
    try:
        pinger.connect()
        check_alive(proc, "pong process")
        return run_for(pinger.roundtrip, seconds, warmup=50, record=True)
    finally:
        pinger.close()


def served(worlds: int, seconds: float, link: Link = PLAIN, sim: str = "bench",
           agent: str = "bench", placement: str = "any") -> Timed:
    """Lockstep ticks of a ``python -m apps.server`` child driven by one client (fixed
    command), placed on the CPUs as :mod:`bench.placement` says."""
    endpoint = free_loopback_endpoint(link.protocol)
    args = Stack(sim, link.server.argv(), endpoint=endpoint).server_command(
        ServerSpec(SCENARIO, AGENTS, worlds, SEED))
    with placed(placement) as where:
        where.pin_server()
        with running(args, stdout=subprocess.DEVNULL) as proc:
            where.pin_client()
            return _served(proc, endpoint, worlds, seconds, link, sim, agent)


def _served(proc: subprocess.Popen, endpoint: str, worlds: int, seconds: float, link: Link,
            sim: str, agent: str) -> Timed:
    """The timed lockstep ticks against a running server child."""
    try:
        client = Client(sim=sim, connect=endpoint, agent=agent,
                        timeout_s=STARTUP_TIMEOUT_S, zenoh_options=link.client)
    except Exception:
        check_alive(proc, "sim_server")
        raise
    try:
        if link.reset:
            client.reset(seed=SEED)
        else:
            client.fetch_latest()
        client.timeout_s = STEP_TIMEOUT_S  # started: a lost server now fails fast
        velocity, direction = fixed_command(worlds)
        return run_for(lambda: client.step(velocity, direction), seconds,
                       warmup=20, record=True)
    finally:
        client.close()


def inprocess(worlds: int, seconds: float) -> tuple[Timed, Timed]:
    """Ticks of a :class:`Stepper` (validation + engine + frame) and of the engine step alone."""
    stepper = wargame_stepper(worlds)
    velocity, direction = fixed_command(worlds)
    agents = stepper.engine.info.agents

    def tick() -> None:
        stepper.step(Command("bench", stepper.tick, agents, velocity, direction))

    with_frames = run_for(tick, seconds, warmup=5)
    engine = stepper.engine
    v64, d64 = velocity.astype(np.float64), direction.astype(np.float64)
    alone = run_for(lambda: engine.step(v64, d64), seconds, warmup=5)
    return with_frames, alone


MPE2_ENV = "simple_spread_v4"
"""The mpe2 anchor's environment (mpe2 1.2 dropped ``simple_spread_v3``)."""


def _missing_module(dist: str, module: str, exc: ImportError, extra: str) -> str:
    """Why an anchor cannot run: ``dist`` is absent, or lacks ``module``."""
    try:
        installed = metadata.version(dist)
    except metadata.PackageNotFoundError:
        return f"{dist} is not installed ({exc}); {extra}"
    return f"{dist} {installed} cannot import {module} ({type(exc).__name__}: {exc})"


def mpe2_spread(seconds: float) -> Timed | str:
    """Env-steps of mpe2 :data:`MPE2_ENV` (N=3, parallel API, random discrete actions)."""
    try:
        spread = importlib.import_module(f"mpe2.{MPE2_ENV}")
    except ImportError as exc:
        return _missing_module("mpe2", f"mpe2.{MPE2_ENV}", exc,
                               "it is a dependency of acs-gateway: pip install -e .")
    env = spread.parallel_env(N=3)
    env.reset(seed=SEED)
    rng = np.random.default_rng(SEED)
    draws = rng.integers(0, 5, size=(4096, 3)).tolist()
    count = [0]

    def step() -> None:
        if not env.agents:
            env.reset()
        actions = draws[count[0] % len(draws)]
        env.step(dict(zip(env.agents, actions, strict=True)))
        count[0] += 1

    try:
        return run_for(step, seconds, warmup=25)
    finally:
        env.close()


def vmas_spread(envs: int, seconds: float, agents: int = 3) -> tuple[Timed, int] | str:
    """Steps of VMAS ``simple_spread`` with ``envs`` vectorised envs on the CPU (random actions).

    Torch's thread count matters on a small machine: the run is made with torch's default
    and, where that is more than one, with one thread too; the faster run and its thread count
    are returned (the baseline at its best here).
    """
    try:
        import torch
        import vmas
    except ImportError as exc:
        return _missing_module("vmas", "vmas", exc,
                               "install the 'bench' extra: pip install -e '.[bench]'")
    env = vmas.make_env("simple_spread", num_envs=envs, device="cpu", continuous_actions=True,
                        seed=SEED, n_agents=agents)
    env.reset()
    gen = torch.Generator().manual_seed(SEED)
    pool = [[torch.rand(envs, 2, generator=gen) * 2 - 1 for _ in range(agents)]
            for _ in range(8)]
    count = [0]

    def step() -> None:
        env.step(pool[count[0] % len(pool)])
        count[0] += 1

    default_threads = torch.get_num_threads()
    best = (run_for(step, seconds, warmup=5), default_threads)
    if default_threads > 1:
        torch.set_num_threads(1)
        try:
            single = run_for(step, seconds, warmup=5)
        finally:
            torch.set_num_threads(default_threads)
        if single.rate > best[0].rate:
            best = (single, 1)
    return best
