"""How every command logs on stderr: plain lines, or JSON lines for a log collector.

``--log-format text`` (the default) writes ``TIME LOGGER MESSAGE``; ``--log-format json`` (or
``ACS_LOG_FORMAT=json`` in the environment, e.g. a compose service's) writes one JSON object
per record: ``time`` (ISO 8601, UTC, milliseconds), ``level``, ``logger``, ``message``, and
``exception`` (the traceback) when there is one, which Loki, Elasticsearch or
``journalctl``-style collectors read without a parsing rule.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
from datetime import UTC, datetime
from typing import TextIO

LOG_FORMATS = ("text", "json")
"""What ``--log-format`` takes."""
LOG_FORMAT_ENV = "ACS_LOG_FORMAT"
"""Environment variable ``--log-format`` defaults to."""
TEXT_FORMAT = "%(asctime)s %(name)s %(message)s"
"""The plain line of ``--log-format text``."""


class JsonLines(logging.Formatter):
    """One JSON object per log record (see the module doc)."""

    def format(self, record: logging.LogRecord) -> str:
        """The record as one line of JSON."""
        line = {"time": datetime.fromtimestamp(record.created, UTC).isoformat(
                    timespec="milliseconds").replace("+00:00", "Z"),
                "level": record.levelname, "logger": record.name,
                "message": record.getMessage()}
        if record.exc_info:
            line["exception"] = self.formatException(record.exc_info)
        return json.dumps(line, ensure_ascii=False)


def default_log_format() -> str:
    """``--log-format``'s default: :data:`LOG_FORMAT_ENV` when it names a format, else text."""
    wanted = os.environ.get(LOG_FORMAT_ENV, "text")
    return wanted if wanted in LOG_FORMATS else "text"


def setup_logging(args: argparse.Namespace, stream: TextIO | None = None) -> None:
    """Configure the root logger from ``--log-level`` and ``--log-format`` (on stderr)."""
    handler = logging.StreamHandler(stream or sys.stderr)
    handler.setFormatter(JsonLines() if getattr(args, "log_format", "text") == "json"
                         else logging.Formatter(TEXT_FORMAT))
    logging.basicConfig(level=args.log_level, handlers=[handler])
