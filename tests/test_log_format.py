"""``--log-format json``: every log record of a command is one JSON object on stderr."""

from __future__ import annotations

import argparse
import io
import json
import logging
import subprocess
import sys

import pytest

from acs_bridge.session import free_loopback_endpoint
from launch.logs import JsonLines, setup_logging


def test_a_record_with_an_exception_is_one_json_line() -> None:
    try:
        raise ValueError("boom")
    except ValueError:
        record = logging.getLogger("acs.test").makeRecord(
            "acs.test", logging.ERROR, __file__, 1, "failed %d times", (3,), sys.exc_info())
    line = JsonLines().format(record)
    assert "\n" not in line
    parsed = json.loads(line)
    assert (parsed["level"], parsed["logger"], parsed["message"]) == (
        "ERROR", "acs.test", "failed 3 times")
    assert parsed["time"].endswith("Z") and "ValueError: boom" in parsed["exception"]


def test_setup_logging_picks_the_format(monkeypatch: pytest.MonkeyPatch) -> None:
    root = logging.getLogger()
    monkeypatch.setattr(root, "handlers", [])
    stream = io.StringIO()
    setup_logging(argparse.Namespace(log_level="INFO", log_format="json"), stream)
    logging.getLogger("acs.x").info("hello %s", "there")
    assert json.loads(stream.getvalue())["message"] == "hello there"


@pytest.mark.e2e
def test_the_server_logs_json_lines_and_a_bad_format_is_refused() -> None:
    endpoint = free_loopback_endpoint()
    done = subprocess.run([sys.executable, "-m", "apps.server", "--log-format", "json",
                           "--idle-timeout", "1", "--listen", endpoint, "--sim", "logfmt"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    lines = done.stderr.splitlines()
    records = [json.loads(line) for line in lines]          # every line is a record
    assert any("--idle-timeout" in r["message"] and r["level"] == "WARNING" for r in records)
    assert {r["logger"] for r in records} >= {"acs.server", "acs.host"}
    bad = subprocess.run([sys.executable, "-m", "apps.server", "--log-format", "xml"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--log-format" in bad.stderr
