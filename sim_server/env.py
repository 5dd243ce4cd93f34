"""``make_env``: the PettingZoo env on the built-in engine, in process or over Zenoh.

    from sim_server.env import make_env
    env = make_env("wargame", agents=3)                          # in process, no Zenoh
    env = make_env("wargame", agents=3, remote={"sim": "default"})  # a running server

It lives here, not in ``acs_bridge``, because the in-process case needs this engine and
``acs_bridge`` imports no engine.
"""

from __future__ import annotations

from typing import Any

from acs_bridge.local import LocalBackend
from acs_bridge.pettingzoo_env import AcsParallelEnv, remote_env
from sim_server.config import load_scenario
from sim_server.engine import AcsEngine


def make_env(scenario: str | None = "wargame", agents: int | None = 3,
             remote: dict[str, Any] | None = None, render_mode: str | None = None
             ) -> AcsParallelEnv:
    """In process on ``scenario`` (name or TOML path) with ``agents`` UAVs (None: the
    scenario's), or over Zenoh when ``remote`` (Client arguments) is given, checked against
    the server's ``info``."""
    if remote is not None:
        return remote_env(remote, scenario, agents, render_mode)
    engine = AcsEngine(load_scenario(scenario or "wargame", agents=agents))
    return AcsParallelEnv(LocalBackend(engine), render_mode=render_mode)
