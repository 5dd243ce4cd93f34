"""``acs-server --metrics``: a Prometheus endpoint whose figures move with the simulation."""

from __future__ import annotations

import re
import socket
import subprocess
import sys

import numpy as np
import pytest
from support import free_port, scrape

from acs_bridge.client import Client, GatewayError
from acs_bridge.metrics import Metrics, parse_address

SIM = "prom"


def test_the_exposition_format() -> None:
    metrics = Metrics()
    metrics.describe("a_total", "counter", "Things.")
    metrics.describe("b_seconds", "histogram", "Times.", buckets=(0.1, 1.0))
    metrics.add("a_total", code='x"y')
    metrics.add("a_total", 2, code='x"y')
    for value in (0.05, 0.5, 5.0):
        metrics.observe("b_seconds", value)
    text = metrics.exposition()
    assert '# TYPE a_total counter\na_total{code="x\\"y"} 3\n' in text
    assert 'b_seconds_bucket{le="0.1"} 1\nb_seconds_bucket{le="1"} 2\n' in text
    assert 'b_seconds_bucket{le="+Inf"} 3\nb_seconds_sum 5.55\nb_seconds_count 3\n' in text
    assert parse_address("9464") == ("127.0.0.1", 9464)
    assert parse_address("0.0.0.0:80") == ("0.0.0.0", 80)
    for bad in ("x", "host:", "70000"):
        with pytest.raises(ValueError, match="metrics"):
            parse_address(bad)


@pytest.mark.e2e
def test_ticks_refusals_and_step_times_are_counted(start_server, endpoint: str) -> None:
    port = free_port()
    start_server(endpoint, "--agents", "3", "--metrics", str(port), sim=SIM)
    before = scrape(port)
    assert before["acs_server_uavs"] == 3 and before["acs_server_worlds"] == 1
    with Client(sim=SIM, connect=endpoint, agent="alpha") as client:
        client.reset(seed=1)
        velocity, direction = np.full((1, 3), 20.0), np.tile([1.0, 0.0, 0.0], (1, 3, 1))
        for _ in range(5):
            client.step(velocity, direction)
        with pytest.raises(GatewayError, match="bad_value"):
            client.step(np.full((1, 3), np.nan), direction)
    after = scrape(port)
    assert after["acs_server_ticks_total"] - before["acs_server_ticks_total"] == 5
    assert after["acs_server_step_seconds_count"] == after["acs_server_ticks_total"]
    assert after["acs_server_commands_accepted_total"] >= 5
    assert after['acs_server_refused_total{code="bad_value"}'] == 1
    assert after["acs_server_owners"] == 3
    assert after["acs_server_frames_published_total"] > before["acs_server_frames_published_total"]


@pytest.mark.e2e
def test_a_bad_or_busy_metrics_address_is_a_clear_error() -> None:
    for address, said in (("nonsense", "not PORT or HOST:PORT"), ("70000", "not in 1..65535")):
        done = subprocess.run([sys.executable, "-m", "apps.server", "--metrics", address,
                               "--listen", f"tcp/127.0.0.1:{free_port()}", "--sim", SIM],
                              capture_output=True, text=True, timeout=120)
        assert done.returncode == 2 and said in done.stderr, done.stderr
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        done = subprocess.run([sys.executable, "-m", "apps.server", "--metrics",
                               str(busy.getsockname()[1]), "--listen",
                               f"tcp/127.0.0.1:{free_port()}", "--sim", SIM],
                              capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and re.search(r"cannot serve metrics on \d+", done.stderr)


def test_every_metric_is_in_the_deployment_doc() -> None:
    from pathlib import Path

    from acs_bridge.server_metrics import server_metrics
    from apps.trainer_metrics import TRAINER_SERIES

    doc = (Path(__file__).parents[1] / "docs" / "deploy.md").read_text()
    names = [line.split()[2] for line in server_metrics(1, 3).exposition().splitlines()
             if line.startswith("# TYPE")] + [name for name, *_ in TRAINER_SERIES]
    assert len(names) == 15 + 8
    for name in names:
        assert f"`{name}`" in doc, name
