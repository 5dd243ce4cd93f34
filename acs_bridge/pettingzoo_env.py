"""A PettingZoo ``ParallelEnv`` over any gateway backend: a Zenoh ``Client`` or a ``LocalBackend``.

    env = remote_env({"sim": "default", "connect": "tcp/127.0.0.1:7447"})   # over Zenoh
    env = AcsParallelEnv(LocalBackend(engine))                                # in process
    obs, infos = env.reset(seed=1)
    while env.agents:
        obs, rewards, terminations, truncations, infos = env.step(
            {agent: env.action_space(agent).sample() for agent in env.agents})

Agents are the UAV ids. An observation is the engine's float32 vector (layout in the
``info`` message's observation fields). An action is four numbers
``[speed m/s, east, north, up]``:

- the speed is clipped to ``[v_min, v_max]`` and the direction components to ``[-1, 1]``
  (the action space's bounds), so any action a policy emits is applied;
- the direction is a vector in the local ENU frame; only its horizontal part counts (the UAVs
  fly at a fixed altitude) and the gateway normalises it;
- a direction with no horizontal part (shorter than ``MIN_HORIZONTAL_NORM``) means "keep the
  current heading", so ``action_space(agent).sample()`` is always a valid action;
- non-finite values are not repaired: the gateway refuses them and ``step`` raises
  :class:`~acs_bridge.client.GatewayError`, with the world unchanged.

An agent missing from ``step``'s actions holds its last command (after a reset: its initial
speed and heading), as the server does for a UAV without a command.

Batched servers: the env plays world ``world`` of the K worlds. Every other world is commanded
to keep each UAV's current speed and heading; it auto-resets on its own and is not reported.
Episodes are world ``world``'s: when it terminates or truncates, ``agents`` empties, and
:meth:`AcsParallelEnv.reset` resets all K worlds.

Over Zenoh the env sees only frames the client has checked (acs_bridge.client: junk is
skipped and counted in ``env.backend.rejected``); if the server restarts in the middle of a
``step``, it raises :class:`~acs_bridge.errors.NewRunError`, and ``reset()`` starts an
episode in the new run.

Seeding follows Gymnasium: ``reset(seed=s)`` resets the engine with ``s`` and seeds a generator
from which each later ``reset()`` draws the next engine seed, so a seeded run is reproducible
end to end; a ``reset()`` before any seed asks the engine for fresh entropy.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from acs_bridge.client import Client
from acs_bridge.messages import Frame, RemoteInfo
from acs_bridge.stepper import MIN_HORIZONTAL_NORM

ACTION_FIELDS = ("speed", "east", "north", "up")
"""Meaning of the four action values: speed in m/s, then an ENU direction vector."""


class Backend(Protocol):
    """What the env needs from a backend; :class:`Client` and :class:`LocalBackend` have it."""

    info: RemoteInfo

    def reset(self, seed: int | None = None) -> Frame:
        """Reset every world and return frame 0."""
        ...

    def step(self, velocity: np.ndarray, direction: np.ndarray,
             uavs: Sequence[str] | None = None) -> Frame:
        """Command (K, M) speeds and (K, M, 3) directions; return the next frame."""
        ...

    def close(self) -> None:
        """Release the backend."""
        ...


def float32_interval(low: float, high: float) -> tuple[np.float32, np.float32]:
    """The widest float32 interval inside ``[low, high]`` (commands travel as float32)."""
    lo, hi = np.float32(low), np.float32(high)
    if lo < low:
        lo = np.nextafter(lo, np.float32(np.inf))
    if hi > high:
        hi = np.nextafter(hi, np.float32(-np.inf))
    return lo, hi


def keep_going(frame: Frame, v_min: float, v_max: float) -> tuple[np.ndarray, np.ndarray]:
    """The command that keeps every UAV's current speed and heading, from a frame's truth.

    Returns (K, N) speeds clipped to ``[v_min, v_max]`` and (K, N, 3) unit ENU directions
    (east where a UAV stands still and has no heading).
    """
    vel = np.asarray(frame.state.uav["vel_enu"], dtype=np.float64)
    speed = np.hypot(vel[..., 0], vel[..., 1])
    direction = np.zeros(vel.shape)
    moving = speed > 0
    direction[..., 0] = np.where(moving, vel[..., 0] / np.where(moving, speed, 1.0), 1.0)
    direction[..., 1] = np.where(moving, vel[..., 1] / np.where(moving, speed, 1.0), 0.0)
    return np.clip(speed, v_min, v_max), direction


class AcsParallelEnv(ParallelEnv[str, np.ndarray, np.ndarray]):
    """The gateway's UAVs as PettingZoo agents, playing world ``world``; owns ``backend``.

    ``frame`` is the latest :class:`Frame` (all K worlds, with the applied commands);
    ``v_min``/``v_max`` are the float32 speed bounds of the action space.
    """

    metadata = {"name": "acs_v0", "render_modes": ["ansi"], "is_parallelizable": True}

    def __init__(self, backend: Backend, world: int = 0, render_mode: str | None = None) -> None:
        info = backend.info.engine
        if not 0 <= world < info.n_worlds:
            raise ValueError(f"world {world} is not one of the backend's {info.n_worlds} worlds")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of "
                             f"{self.metadata['render_modes']}, not {render_mode!r}")
        self.backend = backend
        self.world = world
        self.render_mode = render_mode
        self.possible_agents: list[str] = list(info.agents)
        self.agents: list[str] = []
        self.v_min, self.v_max = float32_interval(info.v_min, info.v_max)
        d, n = info.obs_size, info.n_agents
        self.observation_spaces = {a: spaces.Box(-np.inf, np.inf, (d,), np.float32)
                                   for a in self.possible_agents}
        low = np.array([self.v_min, -1, -1, -1], np.float32)
        high = np.array([self.v_max, 1, 1, 1], np.float32)
        self.action_spaces = {a: spaces.Box(low, high, dtype=np.float32)
                              for a in self.possible_agents}
        self.state_space = spaces.Box(-np.inf, np.inf, (n * d,), np.float32)
        self.frame: Frame | None = None
        self._last_velocity = np.zeros(n)
        self._last_direction = np.zeros((n, 3))
        self._seeds: np.random.Generator | None = None

    def observation_space(self, agent: str) -> spaces.Box:
        """The observation space of ``agent`` (the same object on every call)."""
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        """The action space of ``agent``: ``[speed, east, north, up]`` (same object each call)."""
        return self.action_spaces[agent]

    # -- episodes --------------------------------------------------------------------------

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Reset every world; return observations and infos. ``options`` is not used."""
        if seed is not None:
            self._seeds = np.random.default_rng(seed)
            engine_seed: int | None = seed
        elif self._seeds is not None:
            engine_seed = int(self._seeds.integers(2**31 - 1))
        else:
            engine_seed = None
        self.frame = self.backend.reset(engine_seed)
        self.agents = list(self.possible_agents)
        velocity, direction = keep_going(self.frame, self.v_min, self.v_max)
        self._last_velocity = velocity[self.world]
        self._last_direction = direction[self.world]
        return self._observations(), self._infos()

    def step(self, actions: dict[str, np.ndarray]) -> tuple[
            dict[str, np.ndarray], dict[str, float], dict[str, bool], dict[str, bool],
            dict[str, dict[str, Any]]]:
        """Apply one action per live agent (missing ones hold), advance one tick, report it."""
        if self.frame is None or not self.agents:
            raise RuntimeError("the episode is over (or never began): call reset()")
        unknown = set(actions) - set(self.agents)
        if unknown:
            raise ValueError(f"actions for agents that are not live: {sorted(unknown)}")
        velocity, direction = keep_going(self.frame, self.v_min, self.v_max)
        mine_v, mine_d = self._commands(actions, direction[self.world])
        velocity[self.world], direction[self.world] = mine_v, mine_d
        self.frame = self.backend.step(velocity, direction)
        self._last_velocity, self._last_direction = mine_v, mine_d
        s, w = self.frame.state, self.world
        agents = self.agents
        rewards = {a: float(s.reward[w, i]) for i, a in enumerate(self.possible_agents)
                   if a in agents}
        terminations = dict.fromkeys(agents, bool(s.terminated[w]))
        truncations = dict.fromkeys(agents, bool(s.truncated[w]))
        observations, infos = self._observations(), self._infos()
        if s.terminated[w] or s.truncated[w]:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def _commands(self, actions: dict[str, np.ndarray], heading: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
        """(N,) speeds and (N, 3) directions of this world: the actions, else the last command.

        ``heading`` holds each UAV's current (N, 3) unit direction, used for flat directions.
        """
        velocity, direction = self._last_velocity.copy(), self._last_direction.copy()
        for i, agent in enumerate(self.possible_agents):
            if agent not in actions:
                continue
            action = np.asarray(actions[agent], dtype=np.float64)
            if action.shape != (4,):
                raise ValueError(f"action of {agent} must have shape (4,) {ACTION_FIELDS}, "
                                 f"got {action.shape}")
            velocity[i] = np.clip(action[0], self.v_min, self.v_max)
            direction[i] = np.clip(action[1:], -1.0, 1.0)
            if np.hypot(direction[i, 0], direction[i, 1]) < MIN_HORIZONTAL_NORM:
                direction[i] = heading[i]
        return velocity, direction

    # -- reporting -------------------------------------------------------------------------

    def _observations(self) -> dict[str, np.ndarray]:
        obs = self.frame.state.obs[self.world]
        return {a: np.array(obs[i], dtype=np.float32) for i, a in enumerate(self.possible_agents)
                if a in self.agents}

    def _infos(self) -> dict[str, dict[str, Any]]:
        """Per agent: tick, geodetic and ECEF position, velocity and the step's events."""
        s, w = self.frame.state, self.world
        events = [e for e in s.events if e.get("world") in (w, -1)]
        uav = s.uav
        infos = {}
        for i, agent in enumerate(self.possible_agents):
            if agent not in self.agents:
                continue
            lat, lon, alt = (float(x) for x in uav["lla"][w, i])
            infos[agent] = {
                "tick": self.frame.tick, "episode_step": int(s.episode_step[w]),
                "lat": lat, "lon": lon, "alt": alt,
                "ecef": np.array(uav["ecef"][w, i], dtype=np.float64),
                "enu": np.array(uav["enu"][w, i], dtype=np.float64),
                "vel_enu": np.array(uav["vel_enu"][w, i], dtype=np.float64),
                "events": events,
            }
        return infos

    def state(self) -> np.ndarray:
        """Global state for centralised critics: every agent's observation, concatenated."""
        if self.frame is None:
            raise RuntimeError("call reset() first")
        return np.array(self.frame.state.obs[self.world], dtype=np.float32).reshape(-1)

    def render(self) -> str | None:
        """``ansi``: one line per UAV with its lat/lon/alt and speed; otherwise nothing."""
        if self.render_mode != "ansi" or self.frame is None:
            return None
        uav, w = self.frame.state.uav, self.world
        lines = [f"tick {self.frame.tick} world {w}"]
        for i, agent in enumerate(self.possible_agents):
            lat, lon, alt = uav["lla"][w, i]
            speed = float(np.hypot(*uav["vel_enu"][w, i][:2]))
            lines.append(f"{agent}: lat {lat:.6f} lon {lon:.6f} alt {alt:.1f} m "
                         f"speed {speed:.1f} m/s")
        return "\n".join(lines)

    def close(self) -> None:
        """Close the backend (the env owns it)."""
        self.backend.close()

    def __enter__(self) -> AcsParallelEnv:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def remote_env(remote: dict[str, Any], scenario: str | None = None,
               agents: int | None = None, render_mode: str | None = None) -> AcsParallelEnv:
    """An env over Zenoh; ``remote`` holds :class:`Client` arguments (``sim``, ``connect``...).

    The server decides the scenario; ``scenario`` (when a name) and ``agents`` are checked
    against its ``info`` unless None. The in-process twin is ``sim_server.env.make_env``.
    """
    client = Client(**remote)
    info = client.info.engine
    wrong = []
    if scenario is not None and not Path(scenario).suffix and info.scenario != scenario:
        wrong.append(f"scenario {info.scenario!r}, not {scenario!r}")
    if agents is not None and info.n_agents != agents:
        wrong.append(f"{info.n_agents} agents, not {agents}")
    if wrong:
        client.close()
        raise ValueError(f"simulation {client.info.sim!r} serves " + " and ".join(wrong))
    return AcsParallelEnv(client, render_mode=render_mode)
