"""TorchRL's MAPPO and MADDPG, built as its multi-agent tutorials build them (TorchRL 0.15).

Both follow the tutorials' recipe and hyperparameters, not tuned to our task:

- :class:`Mappo`, after ``tutorials/multiagent_ppo.py``: a shared ``MultiAgentMLP`` policy
  (2 x 256, tanh) giving ``loc, scale`` of a ``TanhNormal`` over the action box, a shared
  centralised ``MultiAgentMLP`` critic (all agents' observations in), ``ClipPPOLoss`` with GAE,
  a ``Collector`` of 6,000 frames per iteration, 30 epochs of 400-frame minibatches drawn
  without replacement, Adam 3e-4, gradients clipped to norm 1;
- :class:`Maddpg`, after ``tutorials/multiagent_competitive_ddpg.py``: a shared
  ``MultiAgentMLP`` actor into a ``TanhDelta``, ``AdditiveGaussianModule`` exploration annealed
  from 0.9 to 0.1, a shared centralised Q critic on observations and actions, ``DDPGLoss``
  (TD(0), l2, target value network soft-updated with tau 0.005), a 1,000,000-frame replay
  buffer sampled at random, 100 updates of 128 frames per 1,000 collected, one Adam (3e-4)
  for the actor and one for the critic, gradients clipped to norm 1.

Where a tutorial counts in total frames (MADDPG anneals its noise over the first half of
them), the recipe counts in the run's budget instead: a run here is limited by wall clock,
so the noise anneals over the first half of the budget (``fraction`` of :meth:`learn`).

A recipe owns its ``collector``; each batch goes to :meth:`learn`; :meth:`exported` gives
the deterministic actor as a traced module, checked against TorchRL's own deterministic
policy on the observations given.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import NormalParamExtractor, TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, RandomSampler, ReplayBuffer
from torchrl.data.replay_buffers.samplers import SamplerWithoutReplacement
from torchrl.envs import EnvBase, ExplorationType, set_exploration_type
from torchrl.modules import (
    AdditiveGaussianModule,
    MultiAgentMLP,
    ProbabilisticActor,
    TanhDelta,
    TanhNormal,
)
from torchrl.objectives import ClipPPOLoss, DDPGLoss, SoftUpdate, ValueEstimators

from study.peers.export import TanhBoxActor, trace

EXPORT_ATOL = 1e-5
"""Largest difference allowed between the traced actor and TorchRL's deterministic policy."""


@dataclass(frozen=True)
class MappoSettings:
    """The MAPPO tutorial's hyperparameters."""

    frames_per_batch: int = 6_000
    num_epochs: int = 30
    minibatch_size: int = 400
    lr: float = 3e-4
    max_grad_norm: float = 1.0
    clip_epsilon: float = 0.2
    gamma: float = 0.99
    lmbda: float = 0.9
    entropy_eps: float = 1e-4
    depth: int = 2
    num_cells: int = 256


@dataclass(frozen=True)
class MaddpgSettings:
    """The competitive-DDPG tutorial's hyperparameters (noise annealed over half the budget)."""

    frames_per_batch: int = 1_000
    memory_size: int = 1_000_000
    n_optimiser_steps: int = 100
    train_batch_size: int = 128
    lr: float = 3e-4
    max_grad_norm: float = 1.0
    gamma: float = 0.99
    polyak_tau: float = 0.005
    sigma_init: float = 0.9
    sigma_end: float = 0.1
    anneal_fraction: float = 0.5
    depth: int = 2
    num_cells: int = 256


def _mlp(n_inputs: int, n_outputs: int, n_agents: int, centralised: bool,
         settings: MappoSettings | MaddpgSettings) -> MultiAgentMLP:
    """The tutorials' network: shared parameters, ``depth`` x ``num_cells``, tanh."""
    return MultiAgentMLP(n_agent_inputs=n_inputs, n_agent_outputs=n_outputs, n_agents=n_agents,
                         centralised=centralised, share_params=True, depth=settings.depth,
                         num_cells=settings.num_cells, activation_class=nn.Tanh)


def _collector(env: EnvBase, policy: nn.Module, frames_per_batch: int) -> Collector:
    """The tutorials' collector, without end (the run's budget stops it); it leaves the env as
    it is (TorchRL 0.15's behaviour; 0.16 would append transforms for recurrent policies,
    and warns about that for these feed-forward ones)."""
    return Collector(env, policy, frames_per_batch=frames_per_batch, total_frames=-1,
                     auto_register_policy_transforms=False)


def _clip_and_step(params: list[nn.Parameter], optimiser: torch.optim.Optimizer,
                   max_norm: float) -> None:
    """The tutorials' step: gradients clipped to ``max_norm``, one step, gradients zeroed."""
    torch.nn.utils.clip_grad_norm_(params, max_norm)
    optimiser.step()
    optimiser.zero_grad()


class _Recipe:
    """What both recipes share: the env's one agent group, its keys and its action box."""

    algo = ""
    settings_class: type[MappoSettings | MaddpgSettings]
    settings: MappoSettings | MaddpgSettings
    frames_per_batch = 0

    def __init__(self, env: EnvBase) -> None:
        if len(env.group_map) != 1:
            raise ValueError(f"the recipes take one group of agents, the env has "
                             f"{sorted(env.group_map)}")
        self.group = next(iter(env.group_map))
        self.n_agents = len(env.group_map[self.group])
        self.obs_key = (self.group, "observation")
        self.action_key = (self.group, "action")
        self.obs_size = env.observation_spec[self.obs_key].shape[-1]
        box = env.full_action_spec_unbatched[self.action_key]
        self.action_size = box.shape[-1]
        self.low, self.high = box.space.low, box.space.high
        self.updates = 0
        """Minibatch updates so far (MADDPG: each steps the actor and the critic)."""
        self.policy: ProbabilisticActor
        self.net: MultiAgentMLP
        self.collector: Collector

    def settings_dict(self) -> dict[str, Any]:
        """The hyperparameters, JSON-like."""
        return asdict(self.settings)

    def learn(self, batch: TensorDictBase, fraction: float,
              should_stop: Callable[[], bool]) -> dict[str, float]:
        """Train on one collected ``batch``; ``fraction`` of the budget is spent; stop early
        between updates when ``should_stop()``. Returns mean losses."""
        raise NotImplementedError

    def _actor(self) -> TanhBoxActor:
        raise NotImplementedError

    def deterministic_actions(self, obs: torch.Tensor) -> torch.Tensor:
        """TorchRL's own deterministic actions for ``(B, N, D)`` observations."""
        td = TensorDict({self.obs_key: obs}, batch_size=obs.shape[:1])
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            return self.policy(td).get(self.action_key)

    def exported(self, obs: torch.Tensor) -> torch.jit.ScriptModule:
        """The deterministic actor traced, after checking it against TorchRL's on ``obs``
        (``(B, N, D)``, B >= 1); ``RuntimeError`` if they differ."""
        traced = trace(self._actor(), obs[0])
        with torch.no_grad():
            ours = traced(obs)
        theirs = self.deterministic_actions(obs)
        gap = float((ours - theirs).abs().max())
        if not gap <= EXPORT_ATOL:
            raise RuntimeError(f"the exported actor differs from TorchRL's deterministic "
                               f"policy by up to {gap:g} (allowed {EXPORT_ATOL:g})")
        return traced


class Mappo(_Recipe):
    """MAPPO as in TorchRL's multi-agent PPO tutorial (module doc)."""

    algo = "mappo"
    settings_class = MappoSettings

    def __init__(self, env: EnvBase, settings: MappoSettings | None = None) -> None:
        super().__init__(env)
        s = self.settings = settings or MappoSettings()
        if s.frames_per_batch < s.minibatch_size:
            raise ValueError(f"frames_per_batch {s.frames_per_batch} is smaller than a "
                             f"minibatch ({s.minibatch_size})")
        self.frames_per_batch = s.frames_per_batch
        self.net = _mlp(self.obs_size, 2 * self.action_size, self.n_agents, False, s)
        policy_module = TensorDictModule(
            nn.Sequential(self.net, NormalParamExtractor()), in_keys=[self.obs_key],
            out_keys=[(self.group, "loc"), (self.group, "scale")])
        self.policy = ProbabilisticActor(
            module=policy_module, spec=env.full_action_spec_unbatched,
            in_keys=[(self.group, "loc"), (self.group, "scale")], out_keys=[self.action_key],
            distribution_class=TanhNormal,
            distribution_kwargs={"low": self.low, "high": self.high}, return_log_prob=True)
        critic = TensorDictModule(
            _mlp(self.obs_size, 1, self.n_agents, True, s), in_keys=[self.obs_key],
            out_keys=[(self.group, "state_value")])
        self.collector = _collector(env, self.policy, s.frames_per_batch)
        self.buffer = ReplayBuffer(storage=LazyTensorStorage(s.frames_per_batch),
                                   sampler=SamplerWithoutReplacement(),
                                   batch_size=s.minibatch_size)
        self.loss = ClipPPOLoss(actor_network=self.policy, critic_network=critic,
                                clip_epsilon=s.clip_epsilon, entropy_coeff=s.entropy_eps,
                                normalize_advantage=False)
        self.loss.set_keys(reward=(self.group, "reward"), action=self.action_key,
                           value=(self.group, "state_value"), done=(self.group, "done"),
                           terminated=(self.group, "terminated"))
        self.loss.make_value_estimator(ValueEstimators.GAE, gamma=s.gamma, lmbda=s.lmbda)
        self.optimiser = torch.optim.Adam(self.loss.parameters(), s.lr)

    def learn(self, batch: TensorDictBase, fraction: float,
              should_stop: Callable[[], bool]) -> dict[str, float]:
        """GAE on the batch, then the epochs of minibatch updates (module doc)."""
        s = self.settings
        with torch.no_grad():
            self.loss.value_estimator(batch, params=self.loss.critic_network_params,
                                      target_params=self.loss.target_critic_network_params)
        self.buffer.extend(batch.reshape(-1))
        totals = {"loss_objective": 0.0, "loss_critic": 0.0, "loss_entropy": 0.0}
        done = 0
        params = list(self.loss.parameters())
        for _ in range(s.num_epochs):
            for _ in range(s.frames_per_batch // s.minibatch_size):
                if should_stop():
                    return _means(totals, done)
                values = self.loss(self.buffer.sample())
                total = values["loss_objective"] + values["loss_critic"] + values["loss_entropy"]
                total.backward()
                _clip_and_step(params, self.optimiser, s.max_grad_norm)
                for key in totals:
                    totals[key] += float(values[key].detach())
                done += 1
                self.updates += 1
        self.collector.update_policy_weights_()
        return _means(totals, done)

    def _actor(self) -> TanhBoxActor:
        return TanhBoxActor(self.net.get_stateful_net(), self.low, self.high,
                            self.action_size)


class Maddpg(_Recipe):
    """MADDPG as in TorchRL's competitive multi-agent DDPG tutorial (module doc)."""

    algo = "maddpg"
    settings_class = MaddpgSettings
    ANNEALING_STEPS = 1000
    """Steps of the noise module's linear annealing, spread over the annealed budget."""

    def __init__(self, env: EnvBase, settings: MaddpgSettings | None = None) -> None:
        super().__init__(env)
        s = self.settings = settings or MaddpgSettings()
        self.frames_per_batch = s.frames_per_batch
        self.net = _mlp(self.obs_size, self.action_size, self.n_agents, False, s)
        self.policy = ProbabilisticActor(
            module=TensorDictModule(self.net, in_keys=[self.obs_key],
                                    out_keys=[(self.group, "param")]),
            spec=env.full_action_spec_unbatched[self.action_key],
            in_keys=[(self.group, "param")], out_keys=[self.action_key],
            distribution_class=TanhDelta,
            distribution_kwargs={"low": self.low, "high": self.high}, return_log_prob=False)
        self.noise = AdditiveGaussianModule(
            spec=self.policy.spec, annealing_num_steps=self.ANNEALING_STEPS,
            action_key=self.action_key, sigma_init=s.sigma_init, sigma_end=s.sigma_end)
        self.annealed = 0
        """Annealing steps taken so far."""
        explore = TensorDictSequential(self.policy, self.noise)
        cat = TensorDictModule(lambda obs, action: torch.cat([obs, action], dim=-1),
                               in_keys=[self.obs_key, self.action_key],
                               out_keys=[(self.group, "obs_action")])
        q = TensorDictModule(_mlp(self.obs_size + self.action_size, 1, self.n_agents, True, s),
                             in_keys=[(self.group, "obs_action")],
                             out_keys=[(self.group, "state_action_value")])
        self.collector = _collector(env, explore, s.frames_per_batch)
        self.buffer = ReplayBuffer(storage=LazyTensorStorage(s.memory_size),
                                   sampler=RandomSampler(), batch_size=s.train_batch_size)
        self.loss = DDPGLoss(actor_network=self.policy,
                             value_network=TensorDictSequential(cat, q),
                             delay_value=True, loss_function="l2")
        self.loss.set_keys(state_action_value=(self.group, "state_action_value"),
                           reward=(self.group, "reward"), done=(self.group, "done"),
                           terminated=(self.group, "terminated"))
        self.loss.make_value_estimator(ValueEstimators.TD0, gamma=s.gamma)
        self.target = SoftUpdate(self.loss, tau=s.polyak_tau)
        self.optimisers = {
            "loss_actor": torch.optim.Adam(
                self.loss.actor_network_params.flatten_keys().values(), lr=s.lr),
            "loss_value": torch.optim.Adam(
                self.loss.value_network_params.flatten_keys().values(), lr=s.lr),
        }

    @property
    def sigma(self) -> float:
        """The exploration noise's current scale."""
        return float(self.noise.sigma)

    def learn(self, batch: TensorDictBase, fraction: float,
              should_stop: Callable[[], bool]) -> dict[str, float]:
        """Store the batch, then the optimiser steps (actor, then critic, then the target)."""
        s = self.settings
        self.buffer.extend(batch.reshape(-1))
        totals = dict.fromkeys(self.optimisers, 0.0)
        done = 0
        for _ in range(s.n_optimiser_steps):
            if should_stop():
                break
            values = self.loss(self.buffer.sample())
            for name, optimiser in self.optimisers.items():
                values[name].backward()
                _clip_and_step(optimiser.param_groups[0]["params"], optimiser,
                               s.max_grad_norm)
                totals[name] += float(values[name].detach())
            self.target.step()
            done += 1
            self.updates += 1
        self.collector.update_policy_weights_()
        due = round(self.ANNEALING_STEPS * min(1.0, fraction / s.anneal_fraction))
        if due > self.annealed:
            self.noise.step(due - self.annealed)
            self.annealed = due
        return {**_means(totals, done), "sigma": round(self.sigma, 4)}

    def _actor(self) -> TanhBoxActor:
        return TanhBoxActor(self.net.get_stateful_net(), self.low, self.high,
                            self.action_size, shift=(self.high - self.low) / 2 + self.low)


def _means(totals: dict[str, float], count: int) -> dict[str, float]:
    """Each total divided by ``count`` (NaN-free: 0 updates give no entries)."""
    return {key: value / count for key, value in totals.items()} if count else {}


RECIPES: dict[str, type[_Recipe]] = {"mappo": Mappo, "maddpg": Maddpg}
"""The recipes by ``--algo`` name."""
