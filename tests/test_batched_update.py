"""The batched learners learn what the agent-after-agent loop learned, and load what it saved.

The N agents' networks are one batched module each (``agents.learn.batched``) and one update
steps all critics, then all actors (``agents.learn.batched_updates``). Checked here against
the loop over per-agent modules it replaced (``bench.per_agent.PerAgentLoop``): the same
initialisation, the same parameters, Adam moments and losses after several updates on the
same batches, the per-agent checkpoint layout, shipped checkpoints flying as their per-agent
modules fly; then the shared parameters (``share_params``), and the CUDA path where a GPU
exists.
"""

from __future__ import annotations

import glob
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from agents.learn.action_map import ACTION_SIZE, canonical
from agents.learn.base import ActorCriticLearner
from agents.learn.batched import BatchedActor, BatchedCritic
from agents.learn.batched_updates import actor_step, critic_step
from agents.learn.checkpoint import load_checkpoint
from agents.learn.device import pick_device
from agents.learn.hparams import Hyperparameters
from agents.learn.learner import Learner
from agents.learn.networks import Actor, Critic, RecurrentActor, unpack_state
from agents.learn.registry import make_learner
from agents.learn.replay import Steps
from apps import train, trainer
from bench.per_agent import PerAgentLoop

N, D = 3, 5
TOL = dict(rtol=1e-5, atol=1e-6)
ROOT = Path(__file__).parents[1]
pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _hparams(algo: str, **kw: Any) -> Hyperparameters:
    base = {"algo": algo, "hidden": 16, "lstm_hidden": 8, "batch_size": 48, "seq_len": 4,
            "burn_in": 2, "buffer_size": 4000, "seed": 7}
    return Hyperparameters.from_dict({**base, **kw})


def _played(learner: Learner, worlds: int = 4, ticks: int = 80) -> Any:
    """The learner's own replay after it acted (with noise) on random observations, every
    tenth world-step a demonstration, episodes ending at random."""
    rng = np.random.default_rng(11)
    replay = learner.make_replay(worlds)
    state = learner.initial_state(worlds)
    obs = rng.normal(size=(worlds, N, D)).astype(np.float32)
    for tick in range(ticks):
        actions, after = learner.act(obs, state, 0.3, rng)
        next_obs = rng.normal(size=(worlds, N, D)).astype(np.float32)
        ended = (rng.random(worlds) < 0.08).astype(np.float32)
        replay.add_steps(Steps(
            worlds=np.arange(worlds), obs=obs, state=state, actions=actions,
            rewards=(obs[:, :, 0] - actions[:, :, 1]).astype(np.float32), next_obs=next_obs,
            next_state=after, terminated=ended, truncated=np.zeros(worlds, np.float32),
            demo=np.full(worlds, float(tick % 10 == 0), np.float32)))
        state, obs = learner.reset_state(after, ended > 0), next_obs
    return replay


def _batches(learner: Learner, n: int) -> list[Any]:
    replay, rng = _played(learner), np.random.default_rng(5)
    return [replay.sample(learner.samples_per_update, rng) for _ in range(n)]


def _assert_states_close(got: Any, want: Any, path: str = "") -> None:
    """Two state dicts (nested dicts and lists of tensors and numbers) equal to TOL."""
    if isinstance(want, dict):
        assert got.keys() == want.keys(), path
        for key in want:
            _assert_states_close(got[key], want[key], f"{path}/{key}")
    elif isinstance(want, list):
        assert len(got) == len(want), path
        for i, (g, w) in enumerate(zip(got, want, strict=True)):
            _assert_states_close(g, w, f"{path}/{i}")
    elif isinstance(want, torch.Tensor):
        assert got.shape == want.shape and got.dtype == want.dtype, path
        torch.testing.assert_close(got, want, **TOL, msg=path)
    else:
        assert got == want, path


def _per_agent_init(learner: ActorCriticLearner) -> dict[str, list[dict[str, Any]]]:
    """The actors' and critics' weights as the per-agent learner initialised them: under
    the seed, N actors one after another, then N critics."""
    hp = learner.hparams
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(hp.seed)
        actors = [Actor(D, ACTION_SIZE, hp.hidden) if hp.algo == "maddpg"
                  else RecurrentActor(D, ACTION_SIZE, hp.hidden, hp.lstm_hidden)
                  for _ in range(N)]
        critics = [Critic(N, learner.critic_obs_size, ACTION_SIZE, hp.hidden)
                   for _ in range(N)]
    return {"actors": [a.state_dict() for a in actors],
            "critics": [c.state_dict() for c in critics]}


@pytest.mark.parametrize("algo", ["maddpg", "mardpg"])
def test_the_batched_networks_start_from_the_per_agent_initialisation(algo: str) -> None:
    learner = make_learner(_hparams(algo), N, D)
    state, expected = learner.state_dict(), _per_agent_init(learner)
    for key in ("actors", "critics", "target_actors", "target_critics"):
        for got, want in zip(state[key], expected[key.removeprefix("target_")], strict=True):
            assert got.keys() == want.keys()
            assert all(torch.equal(got[k], want[k]) for k in want), key


@pytest.mark.parametrize(("algo", "extra"), [
    ("maddpg", {}),
    ("maddpg", {"demo_worlds": 1, "bc_weight": 0.5, "bc_q_filter": True}),
    ("maddpg", {"grad_clip": 0.0, "action_reg": 0.0}),
    ("mardpg", {}),
    ("mardpg", {"burn_in": 0, "seq_len": 1}),
])
def test_an_update_equals_the_agent_after_agent_loop(algo: str, extra: dict[str, Any]) -> None:
    learner = make_learner(_hparams(algo, **extra), N, D)
    batches = _batches(learner, 5)
    loop = PerAgentLoop(make_learner(learner.hparams, N, D))
    _assert_states_close(loop.state_dict(), learner.state_dict())
    for batch in batches:
        expected = loop.update(batch)
        got = learner.update(batch)
        assert list(got) == list(expected)
        assert got == pytest.approx(expected, rel=1e-5, abs=1e-6)
    assert learner.updates == loop.updates == len(batches)
    _assert_states_close(learner.state_dict(), loop.state_dict())


@pytest.mark.parametrize("algo", ["maddpg", "mardpg"])
def test_a_state_saved_by_per_agent_modules_resumes_the_same_training(algo: str) -> None:
    trained = make_learner(_hparams(algo), N, D)
    batches = _batches(trained, 4)
    loop = PerAgentLoop(trained)
    for batch in batches[:2]:
        loop.update(batch)
    resumed = make_learner(trained.hparams, N, D)
    resumed.load_state_dict(loop.state_dict())            # per-agent layout, stacked on load
    _assert_states_close(resumed.state_dict(), loop.state_dict())
    for batch in batches[2:]:
        assert resumed.update(batch) == pytest.approx(loop.update(batch), rel=1e-5, abs=1e-6)
    bad = loop.state_dict()
    bad["actor_opts"][1]["state"][0]["step"] = torch.tensor(99.0)
    with pytest.raises(ValueError, match="step"):
        resumed.load_state_dict(bad)


def _per_agent_actions(payload: dict[str, Any], obs: np.ndarray, learner: Any) -> np.ndarray:
    """Actions of a checkpoint's per-agent actor modules, agent by agent, over (T, K, N, D)
    observations (recurrent actors carry their state from step to step); an actor that sees
    the ``ego`` view gets it, and its direction turned back to east/north, from ``learner``."""
    arch, hp = payload["architecture"], payload["hparams"]
    size, out = learner.actor_input_size, []
    for i, weights in enumerate(payload["learner"]["actors"]):
        raw = torch.from_numpy(obs[:, :, i])                             # (T, K, D)
        seen = learner._actor_in(raw)
        if arch["algo"] == "maddpg":
            actor = Actor(size, ACTION_SIZE, hp["hidden"])
            actor.load_state_dict(weights)
            pre = actor.preactivation(seen)
        else:
            actor = RecurrentActor(size, ACTION_SIZE, hp["hidden"], hp["lstm_hidden"])
            actor.load_state_dict(weights)
            zero = unpack_state(torch.zeros(seen.shape[1], 2, hp["lstm_hidden"]))
            pre, _ = actor.preactivation(seen.transpose(0, 1), zero)     # (K, T, A)
            pre = pre.transpose(0, 1)
        out.append(torch.tanh(learner._actor_out(pre, raw)).detach().numpy())
    return np.stack(out, axis=2)


@pytest.mark.parametrize("path", sorted(glob.glob(str(ROOT / "policies/*/policy.pt"))))
def test_shipped_checkpoints_fly_as_their_per_agent_modules(path: str) -> None:
    learner = load_checkpoint(path).learner
    payload = torch.load(path, map_location="cpu", weights_only=True)
    obs = np.random.default_rng(3).normal(size=(6, 4, learner.n_agents,
                                                learner.obs_size)).astype(np.float32)
    state, acted = learner.initial_state(4), []
    for frame in obs:
        actions, state = learner.act(frame, state)
        acted.append(actions)
    np.testing.assert_allclose(np.stack(acted), _per_agent_actions(payload, obs, learner),
                               atol=1e-6)


# ---- shared parameters --------------------------------------------------------------------

def test_shared_parameters_are_off_by_default_and_saved_only_when_on() -> None:
    assert "share_params" not in Hyperparameters().to_dict()
    on = Hyperparameters(share_params=True)
    assert on.to_dict()["share_params"] is True
    assert Hyperparameters.from_dict(on.to_dict()) == on
    state = make_learner(_hparams("maddpg", share_params=True), N, D).state_dict()
    assert all(len(state[key]) == 1 for key in ("actors", "critics", "actor_opts"))
    assert state["actors"][0]["net.0.weight"].shape[1] == D + N              # obs + one-hot id
    assert state["critics"][0]["net.0.weight"].shape[1] == N * (D + ACTION_SIZE) + N


def test_the_shared_actor_is_one_network_told_which_agent_it_flies() -> None:
    learner = make_learner(_hparams("maddpg", share_params=True), N, D)
    actor = learner.actors.agent(0)
    obs = np.random.default_rng(0).normal(size=(7, N, D)).astype(np.float32)
    obs[:, 1] = obs[:, 0]                                   # agents 0 and 1 see the same
    actions, _ = learner.act(obs, learner.initial_state(7))
    for i in range(N):
        x = torch.cat([torch.from_numpy(obs[:, i]), torch.eye(N)[i].expand(7, N)], dim=-1)
        np.testing.assert_allclose(actions[:, i], actor(x).detach().numpy(), atol=1e-6)
    assert not np.allclose(actions[:, 0], actions[:, 1])    # told apart by their ids


def test_the_shared_critic_learns_from_every_agents_samples() -> None:
    """Its step is one network's step on the N * M rows of all agents, their mean loss."""
    hp = _hparams("maddpg", share_params=True, grad_clip=0.0)
    learner = make_learner(hp, N, D)
    batch = _batches(learner, 1)[0]
    critic = learner.critics.agent(0)
    opt = torch.optim.Adam(critic.parameters(), lr=hp.lr_critic)
    obs, next_obs = torch.from_numpy(batch.obs), torch.from_numpy(batch.next_obs)
    actions = canonical(torch.from_numpy(batch.actions))
    with torch.no_grad():
        target_actor, target_critic = (learner.target_actors.agent(0),
                                       learner.target_critics.agent(0))
        ids = torch.eye(N)
        next_actions = canonical(torch.stack(
            [target_actor(torch.cat([next_obs[:, i], ids[i].expand(len(obs), N)], -1))
             for i in range(N)], dim=1))

    def joint(i: int, o: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        m = len(o)
        return torch.cat([o.reshape(m, -1), a.reshape(m, -1), ids[i].expand(m, N)], dim=-1)

    rows, targets = [], []
    for i in range(N):
        with torch.no_grad():
            next_q = target_critic.net(joint(i, next_obs, next_actions)).squeeze(-1)
        targets.append(torch.from_numpy(batch.rewards[:, i])
                       + hp.gamma * (1 - torch.from_numpy(batch.terminated)) * next_q)
        rows.append(joint(i, obs, actions))
    loss = ((critic.net(torch.cat(rows)).squeeze(-1) - torch.cat(targets)) ** 2).mean()
    opt.zero_grad()
    loss.backward()
    opt.step()
    losses = learner.update(batch)
    assert losses["critic_loss"] == pytest.approx(loss.item(), rel=1e-5)
    for name, value in critic.state_dict().items():
        torch.testing.assert_close(learner.critics.agent(0).state_dict()[name], value, **TOL)


def test_shared_recurrent_actors_keep_a_state_per_agent() -> None:
    learner = make_learner(_hparams("mardpg", share_params=True), N, D)
    obs = np.ones((2, N, D), np.float32)
    _, state = learner.act(obs, learner.initial_state(2))
    assert state.shape == (2, N, 2, 8) and not np.allclose(state[:, 0], state[:, 1])
    batches = _batches(learner, 2)
    for batch in batches:
        losses = learner.update(batch)
        assert np.isfinite(list(losses.values())).all()
    resumed = make_learner(learner.hparams, N, D)
    resumed.load_state_dict(learner.state_dict())
    resumed.load_actor_arrays(learner.actor_arrays())
    assert sorted({k.split(".")[0] for k in learner.actor_arrays()}) == ["0"]
    np.testing.assert_array_equal(resumed.act(obs, state)[0], learner.act(obs, state)[0])
    with pytest.raises(ValueError, match="network"):
        make_learner(_hparams("mardpg"), N, D).load_state_dict(learner.state_dict())


# ---- devices ------------------------------------------------------------------------------

def test_the_update_rules_make_every_tensor_on_the_networks_device() -> None:
    """On the meta device, where a tensor made elsewhere (a hard-coded CPU one) would not
    mix, the critic and actor steps run and leave their losses there."""
    with torch.device("meta"):
        critics = BatchedCritic(N, N, D, hidden=8)
        shared = BatchedActor(1, N, D, hidden=8, agent_ids=True)
        obs, actions = torch.zeros(16, N, D), torch.zeros(16, N, ACTION_SIZE)
        target, mask = torch.zeros(N, 16), torch.ones(16)
        pre = shared.preactivation(obs.transpose(0, 1))
    c_opt = torch.optim.Adam(critics.parameters())
    a_opt = torch.optim.Adam(shared.parameters())
    losses = critic_step(critics, c_opt, obs, actions, target, mask, grad_clip=0.5)
    assert losses.device.type == "meta" and losses.shape == (N,)
    losses = actor_step(critics, shared, a_opt, obs, actions, pre, mask, 1e-3, 0.5)
    assert losses.device.type == "meta" and losses.shape == (N,)


CUDA = pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device here")


@CUDA
@pytest.mark.parametrize("algo", ["maddpg", "mardpg"])
@pytest.mark.parametrize("share", [False, True])
def test_on_cuda_the_learner_learns_what_it_learns_on_the_cpu(algo: str, share: bool) -> None:
    hp = _hparams(algo, share_params=share)
    cpu, gpu = make_learner(hp, N, D), make_learner(hp, N, D, "cuda")
    batches = _batches(cpu, 3)
    for batch in batches:
        # loose: cuDNN's LSTM may round through TF32
        assert gpu.update(batch) == pytest.approx(cpu.update(batch), rel=1e-2, abs=1e-4)
    for module in (gpu.actors, gpu.critics, gpu.target_actors, gpu.target_critics):
        assert all(p.device.type == "cuda" for p in module.parameters())
    moments = [s["exp_avg"] for s in gpu.actor_opt.state.values()]
    assert moments and all(m.device.type == "cuda" for m in moments)
    state = gpu.state_dict()
    back = make_learner(hp, N, D)
    back.load_state_dict(state)                                    # onto the CPU
    obs = np.random.default_rng(1).normal(size=(4, N, D)).astype(np.float32)
    np.testing.assert_allclose(gpu.act(obs, gpu.initial_state(4))[0],
                               back.act(obs, back.initial_state(4))[0], atol=1e-3)


def test_the_device_choice_is_resolved_or_refused_with_its_reason() -> None:
    assert pick_device("cpu") == torch.device("cpu")
    assert pick_device("auto").type == ("cuda" if torch.cuda.is_available() else "cpu")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="no CUDA device"):
            pick_device("cuda")
    with pytest.raises(ValueError, match="unknown device"):
        pick_device("tpu")


def test_acs_train_hands_its_device_to_the_trainer_only_when_asked() -> None:
    parser = train.build_parser()
    for flags, expected in (([], None), (["--device", "auto"], "auto")):
        args = parser.parse_args(flags)
        command = train.trainer_arguments(args, Path("out"), train.resolve_settings(args))
        assert ("--device" in command) == (expected is not None)
        if expected is not None:
            assert command[command.index("--device") + 1] == expected
    assert trainer.build_parser().parse_args(["--device", "cuda"]).device == "cuda"
