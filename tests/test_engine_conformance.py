"""Engine conformance: what every engine behind the gateway must do, checked the same way.

Each engine of ``sim_server.engines.ENGINES`` runs every check below, in process (through
:class:`~acs_bridge.local.LocalBackend` and the :class:`~acs_bridge.stepper.Stepper`, the
code the server runs) and once over Zenoh (``acs-server --engine NAME`` as a process). A new
engine joins by adding a row to :data:`CASES` (docs/engines.md).
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest
from pyproj import Transformer
from support import arrays, assert_identical, commands, trajectory

from acs_bridge import keys
from acs_bridge.client import Client, GatewayError
from acs_bridge.engine import Engine, EngineInfo, StepResult
from acs_bridge.geodesy import LocalFrame
from acs_bridge.local import LocalBackend
from acs_bridge.messages import (
    COMMAND_SOURCES,
    Command,
    Frame,
    frame_from_bytes,
    info_from_message,
    info_to_message,
)
from acs_bridge.schema import ProtocolError
from sim_server.config import SCENARIO_DIR, ScenarioError
from sim_server.engines import ENGINES, make_engine

SIM, AGENT = "conf", "conf"
MM = 1e-3
STATUS_BITS = 1 | 2 | 4 | 8
"""Every status bit the protocol defines; the others are reserved (0)."""


def builtin_with(name: str) -> Callable[[Path, int], str]:
    """``short`` of built-in scenario ``name``: its file with ``max_steps`` steps per episode."""
    def short(tmp_path: Path, max_steps: int) -> str:
        path = tmp_path / "short.toml"
        text = (SCENARIO_DIR / f"{name}.toml").read_text()
        path.write_text(text.replace("max_steps = 1000", f"max_steps = {max_steps}"))
        return str(path)
    return short


wargame_with = builtin_with("wargame")


@dataclass(frozen=True)
class Case:
    """One engine on one scenario, as ``acs-server --engine ENGINE --scenario ...`` serves it."""

    engine: str
    scenario: str
    agents: int
    worlds: int
    steps: int
    """Steps of the trajectories (few for slow engines)."""
    short: Callable[[Path, int], str]
    """A scenario of this engine whose episodes last the given number of steps."""
    needs: str | None = None
    """An optional distribution the engine needs: the case is skipped, saying so, without it."""


CASES = [
    Case("acs-like", "wargame", 3, 2, 8, wargame_with),
    Case("acs-like", "wargame_po", 3, 2, 8, builtin_with("wargame_po")),
    Case("mpe", "simple_spread", 3, 2, 8, lambda _, n: f"simple_spread:max_cycles={n}"),
    Case("jsbsim", "wargame", 3, 2, 3, wargame_with),
    # BlueSky in its own process (docs/engines.md): nothing relaxed; it flies on a sphere, which
    # no check here depends on (tests/test_bluesky_engine.py bounds that difference)
    Case("bluesky", "wargame", 3, 2, 3, wargame_with, needs="bluesky-simulator"),
]
assert {c.engine for c in CASES} == set(ENGINES), "every engine must be in the suite"


@pytest.fixture(scope="module", params=CASES, ids=lambda c: f"{c.engine}-{c.scenario}")
def case(request: pytest.FixtureRequest) -> Case:
    """The engine case under test (skipped when a distribution it needs is missing)."""
    needs = request.param.needs
    if needs is not None:
        try:
            metadata.version(needs)
        except metadata.PackageNotFoundError:
            pytest.skip(f"engine {request.param.engine} needs {needs}, which is not installed")
    return request.param


@pytest.fixture(scope="module")
def engine(case: Case) -> Iterator[Engine]:
    """The case's engine, built once per module (some engines are slow to build)."""
    built = make_engine(case.engine, case.scenario, case.agents, case.worlds)
    yield built
    built.close()


@pytest.fixture
def backend(engine: Engine) -> LocalBackend:
    """An in-process backend over the shared engine (each test resets it)."""
    return LocalBackend(engine, sim=SIM, agent=AGENT)


def sequence(info: EngineInfo, steps: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Valid commands of ``info``'s speed range for ``steps`` steps."""
    return commands(info.n_worlds, info.n_agents, steps, info.v_min, info.v_max)


def check_state(info: EngineInfo, s: StepResult) -> None:
    """Shapes, dtypes and value rules of one state, per ``StepResult`` and the protocol."""
    k, n, r, t = info.n_worlds, info.n_agents, info.n_radars, info.n_targets
    expected = {"obs": ((k, n, info.obs_size), np.float32), "reward": ((k, n), np.float32),
                "terminated": ((k,), np.bool_), "truncated": ((k,), np.bool_),
                "reset": ((k,), np.bool_), "episode": ((k,), np.int32),
                "episode_step": ((k,), np.int32)}
    for group, m in (("uav", n), ("radar", r), ("target", t)):
        expected.update({f"{group}.{key}": ((k, m, 3), np.float64) for key in ("enu", "lla",
                                                                              "ecef")})
    expected.update({"uav.vel_enu": ((k, n, 3), np.float32), "uav.status": ((k, n), np.uint8),
                     "radar.range_m": ((k, r), np.float32), "target.found": ((k, t), np.bool_)})
    got = arrays(Frame(SIM, 0, 0.0, s, None, None, None))
    assert set(got) == set(expected), "StepResult keys differ from the documented ones"
    for key, (shape, dtype) in expected.items():
        assert (got[key].shape, got[key].dtype) == (shape, dtype), key
        if got[key].dtype.kind == "f":
            assert np.isfinite(got[key]).all(), f"{key} is not finite"
    assert not (s.terminated & s.truncated).any(), "terminated and truncated together"
    assert (s.episode_step >= 0).all() and (s.episode_step <= info.max_steps).all()
    assert not (s.uav["status"] & ~np.uint8(STATUS_BITS)).any(), "reserved status bits set"
    assert (s.reward[s.reset] == 0).all(), "a world reset on this step has a reward"
    for event in s.events:
        assert isinstance(event["kind"], str) and -1 <= event["world"] < k, event


def test_info_is_complete_and_survives_the_wire(case: Case, engine: Engine) -> None:
    info = engine.info
    assert info.engine == case.engine, "an engine's info.engine must be its --engine name"
    assert info.scenario and isinstance(info.engine, str)
    assert len(info.agents) == case.agents == len(set(info.agents))
    assert all(keys.check_id(a, "agent id") == a for a in info.agents)
    assert info.n_worlds == case.worlds and info.n_radars >= 0 and info.n_targets >= 0
    assert math.isfinite(info.dt) and info.dt > 0 and info.max_steps >= 1
    lat, lon, alt = info.origin
    assert -90 <= lat <= 90 and -180 <= lon <= 180 and math.isfinite(alt)
    assert 0 <= info.v_min <= info.v_max < math.inf
    names = [f.name for f in info.observation]
    assert names and len(names) == len(set(names))
    assert all(f.size > 0 and f.unit and f.description for f in info.observation)
    json.dumps(info.details)  # JSON-like
    wire = info_to_message(info, SIM, "lockstep", 5.0, 10.0, 2)
    assert info_from_message(wire).engine == info


def test_reset_is_deterministic_for_a_seed(case: Case, backend: LocalBackend) -> None:
    plan = sequence(backend.info.engine, case.steps)
    first, again = trajectory(backend, 4, plan), trajectory(backend, 4, plan)
    assert_identical(first, again)
    other = backend.reset(5).state
    layout = [np.concatenate([s.uav["enu"].ravel(), s.target["enu"].ravel(), s.obs.ravel()])
              for s in (first[0].state, other)]
    assert not np.array_equal(*layout), "a different seed gave the same layout"


def test_frames_carry_ticks_shapes_and_applied_commands(case: Case,
                                                        backend: LocalBackend) -> None:
    info = backend.info.engine
    frames = trajectory(backend, 6, sequence(info, case.steps))
    first = frames[0]
    assert (first.tick, first.time_s, first.applied_velocity) == (0, 0.0, None)
    assert first.state.reset.all() and not first.state.episode_step.any()
    assert not first.state.episode.any() and not first.state.reward.any()
    for tick, (frame, (velocity, direction)) in enumerate(
            zip(frames[1:], sequence(info, case.steps), strict=True), start=1):
        assert (frame.tick, frame.time_s) == (tick, tick * info.dt)
        check_state(info, frame.state)
        live = ~frame.state.reset
        assert (frame.applied_source[live] == COMMAND_SOURCES["command"]).all()
        assert np.array_equal(frame.applied_velocity, velocity.astype(np.float32))
        unit = direction[..., :2] / np.hypot(direction[..., 0], direction[..., 1])[..., None]
        assert np.allclose(frame.applied_direction[..., :2], unit, atol=1e-6)
        steps = frames[tick - 1].state.episode_step + 1
        assert np.array_equal(frame.state.episode_step[live], steps[live])
        assert_identical([frame], [frame_from_bytes(frame.to_bytes())])
    check_state(info, first.state)
    speed, direction = backend.engine.hold_command()
    assert speed.shape == (info.n_worlds, info.n_agents) and np.isfinite(speed).all()
    assert direction.shape == (*speed.shape, 3) and not direction[..., 2].any()
    assert np.allclose(np.hypot(direction[..., 0], direction[..., 1]), 1.0)


def test_commands_apply_on_their_tick_and_are_refused_for_another(
        case: Case, backend: LocalBackend) -> None:
    info = backend.info.engine
    plan = sequence(info, 3)
    reference = trajectory(backend, 8, plan)
    frames = [backend.reset(8)]
    for velocity, direction in plan:
        tick = backend.stepper.tick
        for wrong, code in ((tick + 1, "future_tick"), (tick - 1, "stale_tick")):
            command = Command(AGENT, wrong, info.agents, velocity, direction)
            with pytest.raises(ProtocolError, match=code):
                backend.stepper.step(command)
        assert backend.stepper.tick == tick and backend.latest is frames[-1]
        frames.append(backend.step(velocity, direction))
    assert_identical(reference, frames)
    changed = [plan[0], (np.full_like(plan[1][0], info.v_max), -plan[1][1]), plan[2]]
    other = trajectory(backend, 8, changed)
    assert_identical(reference[:2], other[:2])  # a command changes nothing before its tick
    assert not np.array_equal(reference[2].state.uav["vel_enu"], other[2].state.uav["vel_enu"])


def test_positions_agree_with_pyproj_to_a_millimetre(case: Case,
                                                     backend: LocalBackend) -> None:
    info = backend.info.engine
    to_ecef = Transformer.from_crs("EPSG:4979", "EPSG:4978", always_xy=True)
    enu_frame = LocalFrame(*info.origin)
    frames = trajectory(backend, 3, sequence(info, case.steps))
    for frame in frames:
        for group in ("uav", "radar", "target"):
            truth = getattr(frame.state, group)
            lla, ecef = truth["lla"], truth["ecef"]
            assert (np.abs(lla[..., 0]) <= 90).all() and (np.abs(lla[..., 1]) <= 180).all()
            x, y, z = to_ecef.transform(lla[..., 1], lla[..., 0], lla[..., 2])
            assert np.abs(np.stack([x, y, z], -1) - ecef).max(initial=0) < MM, group
            assert np.abs(enu_frame.enu_to_ecef(truth["enu"]) - ecef).max(initial=0) < MM
    moved = frames[-1].state.uav["ecef"] - frames[0].state.uav["ecef"]
    assert (np.linalg.norm(moved, axis=-1) > 1.0).all(), "the UAVs did not move"


def test_termination_and_truncation_as_specified(case: Case, tmp_path: Path) -> None:
    max_steps = 3
    try:
        short = make_engine(case.engine, case.short(tmp_path, max_steps), case.agents,
                            case.worlds)
    except (ScenarioError, ValueError) as exc:
        pytest.skip(f"engine {case.engine} takes no scenario with a short episode: {exc}")
    with LocalBackend(short, sim=SIM, agent=AGENT) as held:
        info = held.info.engine
        assert info.max_steps == max_steps
        frames = [held.reset(2)]
        for _ in range(2 * max_steps + 2):
            frames.append(held.stepper.step_staged())  # nothing staged: every UAV holds
    for before, frame in itertools.pairwise(frames):
        s, ended = frame.state, before.state.terminated | before.state.truncated
        check_state(info, s)
        assert np.array_equal(s.reset, ended), f"tick {frame.tick}: reset not next-step"
        assert (frame.applied_source[~s.reset] == COMMAND_SOURCES["held"]).all()
        assert np.array_equal(s.episode, before.state.episode + ended)
        assert (s.episode_step[ended] == 0).all() and not s.reward[ended].any()
        assert np.array_equal(s.truncated, ~s.terminated & (s.episode_step == max_steps))
        resets = sorted(e["world"] for e in s.events if e["kind"] == "reset")
        assert resets == list(np.flatnonzero(ended))
        assert all(e["episode"] == s.episode[e["world"]] for e in s.events
                   if e["kind"] == "reset")
        ends = {e["world"]: e for e in s.events if e["kind"] == "episode_end"}
        assert sorted(ends) == list(np.flatnonzero(s.terminated | s.truncated))
        for world, e in ends.items():
            assert e["reason"] == ("terminated" if s.terminated[world] else "truncated")
            assert e["steps"] == s.episode_step[world]
            assert {"arrivals", "detected_uavs"} <= e.keys()
    assert any(f.state.truncated.any() for f in frames), "no episode was truncated"


BAD = [  # (what, change of a valid (velocity, direction, uavs), error code)
    ("NaN speed", lambda v, d, u: (v * np.nan, d, u), "bad_value"),
    ("inf direction", lambda v, d, u: (v, d * np.inf, u), "bad_value"),
    ("speed above v_max", lambda v, d, u: (v * 0 + 1e3, d, u), "bad_value"),
    ("speed below v_min", lambda v, d, u: (v * 0 - 1.0, d, u), "bad_value"),
    ("vertical direction", lambda v, d, u: (v, d * [0, 0, 1], u), "bad_value"),
    ("one speed too many", lambda v, d, u: (np.hstack([v, v[:, :1]]), d, u), "bad_shape"),
    ("a UAV twice", lambda v, d, u: (v[:, [0, 0]], d[:, [0, 0]], (u[0], u[0])), "malformed"),
    ("unknown UAV", lambda v, d, u: (v[:, :1], d[:, :1], ("nobody",)), "unknown_uav"),
]


def test_bad_commands_are_refused_without_changing_the_world(case: Case,
                                                             backend: LocalBackend) -> None:
    info = backend.info.engine
    plan = sequence(info, 2)
    reference = trajectory(backend, 9, plan)
    frames = trajectory(backend, 9, plan[:1])
    hold = backend.engine.hold_command()
    for what, change, code in BAD:
        velocity, direction, uavs = change(*plan[1], info.agents)
        with pytest.raises(GatewayError, match=code) as refused:
            backend.step(velocity, direction, uavs)
        assert refused.value.code == code, what
        assert backend.latest is frames[-1], what
        assert all(np.array_equal(a, b) for a, b in zip(hold, backend.engine.hold_command(),
                                                        strict=True)), what
    frames.append(backend.step(*plan[1]))
    refused = [e for e in frames[-1].state.events if e["kind"] == "refused_command"]
    assert [e["code"] for e in refused] == [code for _, _, code in BAD]
    frames[-1].state.events = [e for e in frames[-1].state.events if e not in refused]
    assert_identical(reference, frames)


def test_over_zenoh_frames_match_the_engine_in_process(case: Case, engine: Engine,
                                                       start_server, endpoint: str) -> None:
    start_server(endpoint, "--engine", case.engine, "--scenario", case.scenario, "--agents",
                 str(case.agents), "--worlds", str(case.worlds), sim=SIM, timeout_s=60.0)
    plan = sequence(engine.info, case.steps)
    with Client(sim=SIM, connect=endpoint, agent=AGENT) as client:
        assert client.info.engine == engine.info
        remote = trajectory(client, 11, plan, refuse_at=1)
    assert_identical(trajectory(LocalBackend(engine, sim=SIM, agent=AGENT), 11, plan,
                                refuse_at=1), remote)
