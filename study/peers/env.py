"""Our PettingZoo env for a peer library: a server of one world, the env over Zenoh, infos off.

The peer trains on :class:`~acs_bridge.pettingzoo_env.AcsParallelEnv` as any PettingZoo user
gets it, unchanged: ``remote_env`` on a server process (``python -m apps.server --worlds 1``)
on a free loopback endpoint. It is the Zenoh env and not the in-process twin
(``sim_server.env.make_env``) because nothing under ``agents`` imports ``sim_server``
(tests/test_layering.py); the gateway is also the road the evaluation takes.

One adapter sits between the env and TorchRL's ``PettingZooWrapper``: :class:`WithoutInfos`
hands over empty infos (and closes the env once, whoever asks first: TorchRL or us). The
wrapper turns every info value into a tensor of the shape it had at the first reset, and our
infos carry the step's events, a list of dicts of varying length, which it cannot convert
(``RuntimeError: Could not infer dtype of dict`` at the first event). Observations, actions,
rewards, terminations and truncations pass through untouched, and TorchRL reads nothing else.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
from pettingzoo.utils.wrappers import BaseParallelWrapper

from acs_bridge.pettingzoo_env import AcsParallelEnv, remote_env
from launch.stack import ServerSpec, Stack

SIM = "peer"
"""Simulation id of the peer's server."""
COMMAND_TIMEOUT_S = 3600.0
"""The server's lockstep wait for a command: a learner busy with updates between two steps
(PPO's epochs take tens of seconds) must find the world where it left it."""


class WithoutInfos(BaseParallelWrapper):
    """A parallel env whose infos are empty dicts (see the module doc for why)."""

    def __init__(self, env: AcsParallelEnv) -> None:
        super().__init__(env)
        self.closed = False
        """Whether :meth:`close` closed the env (a second call does nothing)."""

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """The env's reset, infos emptied."""
        obs, infos = self.env.reset(seed=seed, options=options)
        return obs, {agent: {} for agent in infos}

    def step(self, actions: dict[str, np.ndarray]) -> tuple[
            dict[str, np.ndarray], dict[str, float], dict[str, bool], dict[str, bool],
            dict[str, dict[str, Any]]]:
        """The env's step, infos emptied."""
        obs, rewards, terminations, truncations, infos = self.env.step(actions)
        return obs, rewards, terminations, truncations, {agent: {} for agent in infos}

    def close(self) -> None:
        """Close the env, the first time only."""
        if not self.closed:
            self.closed = True
            self.env.close()


@contextmanager
def served_env(scenario: str, agents: int, seed: int) -> Iterator[WithoutInfos]:
    """Our env over Zenoh on a fresh one-world server of ``scenario`` with ``agents`` UAVs,
    started with ``seed``, infos off; closed and the server stopped on the way out."""
    env = None
    with Stack(SIM) as stack:
        try:
            stack.start_server(ServerSpec(scenario, agents, 1, seed,
                                          command_timeout_s=COMMAND_TIMEOUT_S))
            env = WithoutInfos(remote_env({"sim": SIM, "connect": stack.endpoint,
                                           "agent": "peer"}, scenario, agents))
            yield env
        finally:
            if env is not None:
                env.close()
