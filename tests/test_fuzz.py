"""No message can kill a consumer: junk is counted, skipped, and changes nothing.

Two layers:

- property tests (hypothesis): every mutation of :mod:`junk` (and any bytes at all), handed
  to the decoders and checks the consumers use, is refused with a ``ProtocolError``, never
  another exception, and never accepted;
- an end-to-end run (a real server process, real Zenoh): an agent (a commanding client
  flying the greedy policy), an observer client (the evaluator's metrics), the visualiser's
  feed and recorder, and a weights feed fly one seeded run while another session publishes
  10,000 mutated messages on every key they listen to (``frame``, ``monitor``, ``error``,
  ``weights``), declares junk liveliness tokens and answers their queries with junk. Each
  consumer stays alive and its output (actions, episode metrics, recording, weights) equals
  that of the same run without the junk.
"""

from __future__ import annotations

import hashlib
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pytest
import zenoh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from junk import (
    ERROR_MUTATORS,
    FRAME_MUTATORS,
    WEIGHTS_MUTATORS,
    junk,
    plain,
    random_bytes,
    truncated,
    wrong_kind,
    wrong_version,
)
from support import DEADLINE_S, Proc

from acs_bridge import keys
from acs_bridge.client import Client
from acs_bridge.history import history_from_bytes
from acs_bridge.local import LocalBackend
from acs_bridge.messages import (
    error_from_bytes,
    error_message,
    info_from_message,
    weights_from_bytes,
    weights_to_bytes,
)
from acs_bridge.schema import ProtocolError
from acs_bridge.session import free_loopback_endpoint, open_client
from acs_bridge.validate import read_frame
from agents.evaluation.metrics import EpisodeTracker
from agents.pilots.scripted import GreedyPolicy
from agents.viz.feed import MonitorFeed
from agents.viz.recorder import Recorder
from apps.weights_link import WeightsFeed, WeightsPublisher
from sim_server.config import load_scenario
from sim_server.engine import AcsEngine

SIM, RUN, ME = "fuzz", "a1b2c3d4", "me"
K, N = 2, 3


def _templates() -> tuple[object, list[dict], dict, dict]:
    """The engine info and real messages of this simulation to mutate."""
    with LocalBackend(AcsEngine(load_scenario("wargame", agents=N), n_worlds=K),
                      sim=SIM) as backend:
        frames = [backend.reset(seed=1)]
        frames.append(backend.step(np.full((K, N), 20.0), np.ones((K, N, 3))))
        info = backend.info
    for frame in frames:
        frame.run = RUN
    error = plain(error_message(SIM, "bad_value", "why", ME, 3, 3))
    weights = plain(weights_to_bytes(SIM, 4, "maddpg", {"0.w": np.ones((2, 2))}, 0.1,
                                     {"n_agents": N}, 2))
    return info, [plain(f.to_bytes()) for f in frames], error, weights


INFO, FRAMES, ERROR, WEIGHTS = _templates()
PROPERTY = settings(max_examples=600, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


def frame_accepted(payload: bytes) -> bool:
    """What a client takes (acs_bridge.client): a checked frame of this sim and run."""
    try:
        frame = read_frame(payload, INFO.engine, INFO.limits.max_frame_bytes)
    except ProtocolError:
        return False
    return frame.sim == SIM and frame.run == RUN


def mutated(mutators: tuple, seed: int, which: int, template: dict) -> bytes:
    return mutators[which % len(mutators)](template, np.random.default_rng(seed))


@PROPERTY
@given(seed=st.integers(0, 2**32 - 1), which=st.integers(0, 100), index=st.integers(0, 1))
def test_no_mutated_frame_is_accepted(seed: int, which: int, index: int) -> None:
    assert not frame_accepted(mutated(FRAME_MUTATORS, seed, which, FRAMES[index]))


@PROPERTY
@given(payload=st.binary(max_size=600))
def test_no_bytes_are_a_frame_error_weights_history_or_info(payload: bytes) -> None:
    assert not frame_accepted(payload)
    for decode in (weights_from_bytes, history_from_bytes, info_from_message):
        try:
            decode(payload)
        except ProtocolError:
            continue
        raise AssertionError(f"{decode.__name__} accepted {payload!r}")


@PROPERTY
@given(seed=st.integers(0, 2**32 - 1), which=st.integers(0, 100))
def test_no_mutated_error_or_weights_is_taken(seed: int, which: int) -> None:
    try:
        error = error_from_bytes(mutated(ERROR_MUTATORS, seed, which, ERROR))
    except ProtocolError:
        error = None
    assert error is None or error["sim"] != SIM or error["agent"] != ME or \
        error["code"] != "bad_value" or error["reason"] != "why"
    try:
        weights = weights_from_bytes(mutated(WEIGHTS_MUTATORS, seed, which, WEIGHTS))
    except ProtocolError:
        return
    assert weights.sim != SIM


# -- end to end ------------------------------------------------------------------------------

TICKS = 1200
"""Ticks the agent answers in each run."""
PER_KEY = 10_000
"""Junk messages per key."""
TOKENS = 100
"""Junk liveliness tokens."""
WEIGHTS_AT = (100, 300, 500)
"""Answered ticks at which the trainer side publishes weights versions 0, 1, 2."""


@dataclass
class Outputs:
    """What each consumer produced in one run."""

    actions: list[tuple[int, str]] = field(default_factory=list)
    """Agent: (tick, digest of its observation and command) per answered frame."""
    episodes: list[dict] = field(default_factory=list)
    """Observer: the episodes the evaluator's tracker finished."""
    observed: list[int] = field(default_factory=list)
    """Observer: ticks delivered, in order."""
    recording: list[tuple[int, str]] = field(default_factory=list)
    """Visualiser: (timeline tick, digest of the UAV positions) of every frame logged."""
    weights: int = -1
    """Weights feed: the newest version it took."""
    own_errors: list[dict] = field(default_factory=list)
    """Errors addressed to the agent."""


class Journal:
    """A recorder logger that keeps what the visualiser would draw."""

    def __init__(self, out: Outputs) -> None:
        self.out = out

    def start(self, info: object, world: int) -> None:
        pass

    def log(self, batch: object) -> None:
        for tick, enu in zip(batch.ticks, batch.uav_enu, strict=True):
            self.out.recording.append((int(tick), hashlib.sha1(enu.tobytes()).hexdigest()))

    def close(self) -> None:
        pass


def digest(*arrays: np.ndarray) -> str:
    h = hashlib.sha1()
    for a in arrays:
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


class Consumers:
    """The four consumers on one session, and one loop that drives them all."""

    def __init__(self, endpoint: str) -> None:
        self.agent = Client(sim=SIM, connect=endpoint, agent=ME, timeout_s=DEADLINE_S)
        session = self.agent.session
        self.observer = Client(sim=SIM, agent="obs", session=session, commands=False,
                               observer=True)
        self.feed = MonitorFeed(SIM, session=session, capacity=256)
        self.weights = WeightsFeed(session, SIM)
        self.publisher = WeightsPublisher(session, SIM)
        self.out = Outputs()
        self.tracker = EpisodeTracker(self.agent.info.engine.n_targets)
        self.recorder = Recorder(self.feed.info, Journal(self.out), world=1, max_batch=64)
        self.recorder.ingest(self.recorder.decode([self.feed.latest()]))
        self.policy = GreedyPolicy(self.agent.info.engine)

    def drain(self) -> None:
        """Take what the observers, the feed and the weights feed have."""
        for frame in self.observer.poll_frames(4096):
            self.out.observed.append(frame.tick)
            self.out.episodes += [asdict(r) for r in self.tracker.add(frame)]
        if (got := self.feed.poll(4096)):
            self.recorder.ingest(self.recorder.decode(got))
        if (weights := self.weights.newest()) is not None:
            self.out.weights = max(self.out.weights, weights.version)
        self.out.own_errors += [e for e in self.agent.errors() if e["agent"] == ME]

    def fly(self) -> None:
        """Answer TICKS frames, then let every observer catch up with the last one."""
        frame = self.agent.fetch_latest()
        while len(self.out.actions) < TICKS:
            if frame is not None and (not self.out.actions
                                      or frame.tick > self.out.actions[-1][0]):
                velocity, direction = self.policy.act(np.asarray(frame.state.obs))
                self.agent.send(velocity, direction, tick=frame.tick)
                self.out.actions.append((frame.tick, digest(frame.state.obs, velocity,
                                                            direction)))
                if len(self.out.actions) in WEIGHTS_AT:
                    self.publisher.publish(weights_to_bytes(
                        SIM, WEIGHTS_AT.index(len(self.out.actions)), "maddpg",
                        {"0.w": np.ones(2)}, 0.1))
            self.drain()
            frame = self.agent.next_frame(timeout_s=0.01)
        last = self.agent.next_frame(timeout_s=2.0) or self.agent.latest  # the final frame
        deadline = time.monotonic() + DEADLINE_S
        while (not self.out.observed or self.out.observed[-1] < last.tick
               or (self.recorder.stats.last_tick or 0) < last.tick):
            assert time.monotonic() < deadline, "an observer did not catch up"
            self.drain()
            self.observer.next_frame(0.0)

    def close(self) -> None:
        self.publisher.close()
        self.weights.close()
        self.feed.close()
        self.observer.close()
        self.agent.close()


class Junk:
    """Another session that floods every key the consumers listen to."""

    def __init__(self, endpoint: str, template: bytes) -> None:
        rng = np.random.default_rng(7)
        frame = plain(template)
        error = plain(error_message(SIM, "bad_value", "why", "someone_else", 0, 0))
        weights = plain(weights_to_bytes(SIM, 99, "maddpg", {"0.w": np.ones(2)}, 0.1))
        self.streams = {
            keys.frame(SIM): junk(frame, FRAME_MUTATORS, PER_KEY, rng),
            keys.monitor(SIM): junk(frame, FRAME_MUTATORS, PER_KEY, rng),
            keys.error(SIM): junk(error, ERROR_MUTATORS, PER_KEY, rng),
            keys.weights(SIM): junk(weights, WEIGHTS_MUTATORS, PER_KEY, rng)}
        self.replies = junk(frame, (random_bytes, truncated, wrong_version, wrong_kind),
                            4096, rng)
        self.session = open_client(endpoint)
        self.sent = 0
        self.queries = 0
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self._flood, daemon=True),
                         threading.Thread(target=self._answer, daemon=True)]

    def start(self) -> None:
        for thread in self._threads:
            thread.start()

    def _flood(self) -> None:
        publishers = {key: self.session.declare_publisher(
            key, congestion_control=zenoh.CongestionControl.BLOCK) for key in self.streams}
        tokens = [self.session.liveliness().declare_token(keys.alive(SIM, f"junk{i}"))
                  for i in range(TOKENS)]
        for i in range(PER_KEY):
            for key, payloads in self.streams.items():
                publishers[key].put(payloads[i])
                self.sent += 1
            if i % 50 == 0:
                time.sleep(0.001)  # let the consumers' thread in
        for token in tokens:
            token.undeclare()

    def _answer(self) -> None:
        queryables = [self.session.declare_queryable(key) for key in
                      (keys.history(SIM), keys.latest(SIM), keys.info(SIM))]
        while not self._stop.is_set():
            for queryable in queryables:
                query = queryable.try_recv()
                if query is not None:
                    with query:
                        query.reply(query.key_expr, self.replies[self.queries % 4096])
                    self.queries += 1
            self._stop.wait(0.001)

    def flooding(self) -> bool:
        return self._threads[0].is_alive()

    def close(self) -> None:
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout=DEADLINE_S)
        self.session.close()


def one_run(tmp_path: Path, procs: list[Proc], with_junk: bool) -> tuple[Outputs, dict]:
    """A fresh server, the consumers, TICKS answered ticks (with the junk flood or not)."""
    endpoint = free_loopback_endpoint()
    scenario = tmp_path / "short.toml"
    scenario.write_text(f'name = "short"\n[uav]\ncount = {N}\n[episode]\nmax_steps = 60\n')
    procs.append(server := Proc("-m", "apps.server", "--listen", endpoint, "--sim", SIM,
                                "--scenario", str(scenario), "--worlds", str(K),
                                "--command-timeout", "60", "--log-level", "INFO"))
    server.wait_line("serving")
    consumers = Consumers(endpoint)
    flood = Junk(endpoint, consumers.agent.latest.to_bytes() if consumers.agent.latest
                 else consumers.agent.fetch_latest().to_bytes()) if with_junk else None
    try:
        if flood is not None:
            flood.start()
        consumers.fly()
        if flood is not None:
            assert not flood.flooding(), "the flood outlasted the run: raise TICKS"
        counts = {"agent": consumers.agent.rejected.total,
                  "observer": consumers.observer.rejected.total,
                  "feed": consumers.feed.client.rejected.total,
                  "weights": consumers.weights.rejected.total,
                  "sent": flood.sent if flood else 0, "queries": flood.queries if flood else 0,
                  "lost": consumers.observer.lost_frames + consumers.feed.lost_frames}
        return consumers.out, counts
    finally:
        consumers.close()
        if flood is not None:
            flood.close()
        server.kill()


@pytest.mark.e2e
def test_every_consumer_survives_a_flood_of_junk_unchanged(tmp_path: Path,
                                                            procs: list[Proc]) -> None:
    clean, _ = one_run(tmp_path, procs, with_junk=False)
    flooded, counts = one_run(tmp_path, procs, with_junk=True)
    assert counts["sent"] == 4 * PER_KEY
    assert counts["agent"] >= 2 * PER_KEY, counts        # every junk frame and error
    assert counts["weights"] >= PER_KEY, counts
    assert counts["observer"] > 0 and counts["feed"] > 0 and counts["lost"] == 0, counts
    assert len(flooded.actions) == TICKS
    assert flooded.actions == clean.actions
    assert flooded.episodes == clean.episodes and clean.episodes
    assert flooded.observed == clean.observed
    assert flooded.recording == clean.recording and clean.recording
    assert flooded.weights == clean.weights == len(WEIGHTS_AT) - 1
    assert flooded.own_errors == clean.own_errors == []
    print(f"junk refused: {counts}")
