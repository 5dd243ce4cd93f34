"""The ``weights`` message: round trip, refusal of bad payloads, and actors rebuilt from it."""

from __future__ import annotations

import msgpack
import numpy as np
import pytest

from acs_bridge import keys
from acs_bridge.engine import EngineInfo, ObservationField
from acs_bridge.messages import Weights, weights_from_bytes, weights_to_bytes
from acs_bridge.schema import ProtocolError, encode
from agents.learn.hparams import Hyperparameters
from agents.learn.registry import make_learner
from agents.pilots.learned import LearnedPolicy, weights_config


def _arrays() -> dict[str, np.ndarray]:
    return {"0.net.0.weight": np.arange(6, dtype=np.float64).reshape(2, 3),
            "0.net.0.bias": np.array([0.5, -1.0], np.float32)}


def _body(**change: object) -> dict:
    body = {"sim": "s", "version": 1, "algo": "maddpg", "noise_std": 0.1, "config": {},
            "arrays": {"a": np.zeros(2, np.float32)}}
    body.update(change)
    return body


def test_round_trip_makes_float32() -> None:
    payload = weights_to_bytes("s1", 7, "mardpg", _arrays(), 0.25, {"n_agents": 2})
    w = weights_from_bytes(payload)
    assert isinstance(w, Weights)
    assert (w.sim, w.version, w.algo, w.noise_std, w.config) == ("s1", 7, "mardpg", 0.25,
                                                                 {"n_agents": 2})
    assert set(w.arrays) == set(_arrays())
    for name, value in _arrays().items():
        assert w.arrays[name].dtype == np.float32
        np.testing.assert_array_equal(w.arrays[name], value.astype(np.float32))
    assert keys.weights("s1") == "acs/s1/weights"


@pytest.mark.parametrize("version, noise", [(-1, 0.1), (True, 0.1), (1, float("nan")),
                                            (1, -0.5)])
def test_encoder_refuses_bad_values(version: object, noise: float) -> None:
    with pytest.raises(ValueError):
        weights_to_bytes("s", version, "maddpg", _arrays(), noise)  # type: ignore[arg-type]


@pytest.mark.parametrize("payload, code", [
    (b"\xc1garbage", "malformed"),
    (encode("error", {"code": "x", "reason": "y"}), "bad_kind"),
    (encode("weights", _body(version=-3)), "bad_value"),
    (encode("weights", _body(noise_std=float("inf"))), "bad_value"),
    (encode("weights", _body(arrays={})), "malformed"),
    (encode("weights", _body(arrays={"a": np.zeros(2, np.int32)})), "bad_dtype"),
    (encode("weights", _body(arrays={"a": np.array([np.nan], np.float32)})), "bad_value"),
    (encode("weights", _body(arrays={"a": [1.0, 2.0]})), "malformed"),
    (encode("weights", {k: v for k, v in _body().items() if k != "algo"}), "malformed"),
    (encode("weights", _body(version="1")), "malformed"),
])
def test_bad_payloads_are_refused(payload: bytes, code: str) -> None:
    with pytest.raises(ProtocolError) as err:
        weights_from_bytes(payload)
    assert err.value.code == code


def test_other_protocol_version_is_refused() -> None:
    payload = msgpack.packb({"protocol": 99, "kind": "weights"})
    with pytest.raises(ProtocolError) as err:
        weights_from_bytes(payload)
    assert err.value.code == "version"


def _info(n_agents: int = 2, obs_size: int = 4) -> EngineInfo:
    return EngineInfo(engine="test", scenario="unit",
                      agents=tuple(f"uav{i}" for i in range(n_agents)), n_worlds=3,
                      n_radars=0, n_targets=1, dt=1.0, max_steps=10, origin=(0.0, 0.0, 0.0),
                      observation=(ObservationField("x", obs_size, "", ""),), v_min=10.0,
                      v_max=30.0)


@pytest.mark.parametrize("algo", ["maddpg", "mardpg"])
def test_actors_rebuilt_from_a_message_act_the_same(algo: str) -> None:
    source = make_learner(Hyperparameters(algo=algo, seed=3, hidden=16, lstm_hidden=8), 2, 4)
    payload = weights_to_bytes("s", 2, algo, source.actor_arrays(), 0.0, weights_config(source))
    policy = LearnedPolicy.from_weights(weights_from_bytes(payload), _info())
    assert policy.version == 2
    obs = np.random.default_rng(0).normal(size=(3, 2, 4)).astype(np.float32)
    expected, _ = source.act(obs, source.initial_state(3))
    frame = _FakeFrame(obs, np.zeros(3, bool))
    np.testing.assert_allclose(policy.actions(frame), expected, atol=1e-6)


def test_unfit_weights_are_refused() -> None:
    small = make_learner(Hyperparameters(hidden=8), 2, 4)
    big = make_learner(Hyperparameters(hidden=16), 2, 4)
    policy = LearnedPolicy(big, _info())
    wrong = weights_from_bytes(weights_to_bytes("s", 1, "maddpg", small.actor_arrays(), 0.0))
    with pytest.raises(ValueError):
        policy.load_weights(wrong)
    other_algo = weights_from_bytes(weights_to_bytes("s", 1, "mardpg", big.actor_arrays(), 0.0))
    with pytest.raises(ValueError):
        policy.load_weights(other_algo)
    assert policy.version == -1


class _FakeState:
    def __init__(self, obs: np.ndarray, reset: np.ndarray) -> None:
        self.obs, self.reset = obs, reset


class _FakeFrame:
    def __init__(self, obs: np.ndarray, reset: np.ndarray) -> None:
        self.state = _FakeState(obs, reset)
