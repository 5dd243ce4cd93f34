"""The command-line flags every command shares, defined once: names, meanings, defaults, checks.

Every command (``apps``) and every ``python -m`` script (``bench``, ``study``) builds its
parser with :func:`command_parser` and takes its shared flags from here:

- ``--sim ID`` (:func:`add_sim`): the simulation id, the ``<sim>`` of ``acs/<sim>/...``;
  default the environment's ``ACS_SIM``, else ``default``;
- ``--connect`` and the Zenoh configuration flags (:func:`add_connection`);
- ``--idle-timeout SECONDS`` (:func:`add_idle_timeout`): exit once nothing has been heard for
  that long (for a server: no client; for a client: no frame); ``0`` means never;
- ``--connect-timeout SECONDS`` (:func:`add_connect_timeout`): how long a client waits at
  start for its server to answer;
- ``--out PATH`` (:func:`add_out`): where the command writes what it makes (a report, a
  recording, a run folder);
- ``--progress-every SECONDS`` (:func:`add_progress_every`): a progress line on stderr that
  often; ``0`` means none;
- ``--log-level`` and ``--log-format text|json`` (:func:`add_log_level`);
- ``--device`` (:func:`add_device`): where a learner's networks and updates run;
- ``--metrics [HOST:]PORT`` (:func:`add_metrics`): a Prometheus endpoint.

Numbers are checked by the argparse types :func:`positive_int`, :func:`non_negative_int`,
:func:`positive_float`, :func:`non_negative_float` and :func:`port`, so a bad value is an
argparse error (exit 2) that names the flag. Help text is plain: defaults are shown once, and
the reStructuredText markup of docstrings (````code````, ``:func:`x```) is dropped.
"""

from __future__ import annotations

import argparse
import math
import os
import re
from collections.abc import Callable
from pathlib import Path

from acs_bridge.metrics import DEFAULT_HOST, parse_address
from acs_bridge.session import add_server_endpoint_argument
from launch.logs import LOG_FORMAT_ENV, LOG_FORMATS, default_log_format

SIM_ENV = "ACS_SIM"
"""Environment variable a command's ``--sim`` defaults to."""
DEFAULT_SIM = "default"
"""The simulation id when neither ``--sim`` nor :data:`SIM_ENV` says."""
LOG_LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR")
"""What ``--log-level`` takes."""
CONNECT_TIMEOUT_S = 30.0
"""Default of ``--connect-timeout``: how long a client waits for its server at start."""
DEVICES = ("auto", "cpu", "cuda")
"""What ``--device`` takes: ``auto`` is CUDA where torch sees a CUDA device, else the CPU."""

_ROLE = re.compile(r":[a-z]+:`~?([^`]+)`")


def plain(text: str) -> str:
    """``text`` with the reStructuredText markup of docstrings removed (roles keep their last
    dotted name, double backquotes go)."""
    text = _ROLE.sub(lambda m: m.group(1).rsplit(".", 1)[-1], text)
    return text.replace("``", "")


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Keeps the description's line breaks; adds ``(default: X)`` to a flag's help only when
    it has a meaningful default and its help does not already say one."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = plain(action.help or "")
        default = action.default
        if ("default" in text or not shows_default(default)
                or action.option_strings == [] or isinstance(action, _NO_DEFAULT_ACTIONS)):
            return text
        return f"{text} (default: {'%(default)s'})" if text else "(default: %(default)s)"


_NO_DEFAULT_ACTIONS = (argparse._HelpAction, argparse._VersionAction)


def shows_default(default: object) -> bool:
    """Whether a flag's default is worth showing (not None, False, suppressed or empty; 0 is
    shown)."""
    return not (default is None or default is False or default is argparse.SUPPRESS
                or default == [] or default == "")


def command_parser(prog: str, doc: str | None, **kwargs: object) -> argparse.ArgumentParser:
    """The parser of command ``prog``, its description the module docstring ``doc`` (plain)."""
    return argparse.ArgumentParser(prog=prog, description=plain(doc or "").strip() or None,
                                   formatter_class=HelpFormatter, **kwargs)


def default_sim() -> str:
    """The simulation id when ``--sim`` is not given: :data:`SIM_ENV`, else :data:`DEFAULT_SIM`."""
    return os.environ.get(SIM_ENV) or DEFAULT_SIM


def add_sim(parser: argparse.ArgumentParser, what: str = "the simulation") -> None:
    """``--sim``: the simulation id (env :data:`SIM_ENV`, else :data:`DEFAULT_SIM`)."""
    parser.add_argument("--sim", default=default_sim(), metavar="ID",
                        help=f"id of {what}, the <sim> of acs/<sim>/... (env {SIM_ENV}; "
                        f"default: {DEFAULT_SIM})")


def add_connection(parser: argparse.ArgumentParser) -> None:
    """``--connect`` (the server's Zenoh endpoints) and the Zenoh configuration flags."""
    add_server_endpoint_argument(parser)


def add_connect_timeout(parser: argparse.ArgumentParser,
                        default: float = CONNECT_TIMEOUT_S) -> None:
    """``--connect-timeout``: seconds a client waits at start for its server to answer."""
    parser.add_argument("--connect-timeout", type=positive_float, default=default,
                        metavar="SECONDS",
                        help="seconds to wait at start for the server to answer")


def add_idle_timeout(parser: argparse.ArgumentParser, default: float, heard: str) -> None:
    """``--idle-timeout``: exit once nothing of ``heard`` came for that long; 0: never."""
    parser.add_argument("--idle-timeout", type=non_negative_float, default=default,
                        metavar="SECONDS",
                        help=f"exit once {heard} for this many seconds; 0: never")


def idle_limit(seconds: float) -> float | None:
    """The idle limit ``--idle-timeout`` asks for: None (never) for 0."""
    return seconds if seconds > 0 else None


def add_progress_every(parser: argparse.ArgumentParser, default: float, what: str) -> None:
    """``--progress-every``: a line on stderr saying ``what`` every that many seconds; 0: none."""
    parser.add_argument("--progress-every", type=non_negative_float, default=default,
                        metavar="SECONDS",
                        help=f"seconds between progress lines on stderr ({what}; 0: none)")


def add_out(parser: argparse.ArgumentParser, what: str, default: Path | None = None) -> None:
    """``--out PATH``: where the command writes ``what``."""
    parser.add_argument("--out", type=Path, default=default, metavar="PATH",
                        help=f"where to write {what}")


def add_device(parser: argparse.ArgumentParser, default: str = "cpu") -> None:
    """``--device``: where the learner's networks, batches and updates live (one of
    :data:`DEVICES`; ``agents.learn.device.pick_device`` resolves it)."""
    parser.add_argument("--device", default=default, choices=DEVICES,
                        help="where the learner's networks, its sampled batches and its "
                        "updates live: cpu, cuda, or auto (cuda where torch sees a CUDA "
                        "device, else cpu)")


def metrics_address(text: str) -> str:
    """argparse type of ``--metrics``: ``PORT`` or ``HOST:PORT``, checked."""
    try:
        parse_address(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def add_metrics(parser: argparse.ArgumentParser, what: str) -> None:
    """``--metrics [HOST:]PORT``: serve Prometheus metrics there (:mod:`acs_bridge.metrics`)."""
    parser.add_argument("--metrics", default=None, metavar="[HOST:]PORT", type=metrics_address,
                        help=f"serve Prometheus metrics ({what}) on http://HOST:PORT/metrics; "
                        f"HOST defaults to {DEFAULT_HOST}; off unless given")


def add_log_level(parser: argparse.ArgumentParser, default: str = "INFO") -> None:
    """``--log-level``: how much the command logs on stderr; ``--log-format``: as plain
    lines or JSON lines (:mod:`launch.logs`)."""
    parser.add_argument("--log-level", default=default, choices=LOG_LEVELS,
                        help="how much to log on stderr")
    parser.add_argument("--log-format", default=default_log_format(), choices=LOG_FORMATS,
                        help=f"log lines as plain text or one JSON object each (default: "
                        f"${LOG_FORMAT_ENV}, else text)")


def _number(text: str, kind: type[int] | type[float]) -> int | float:
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"not {'an integer' if kind is int else 'a number'}: {text!r}") from None
    if kind is float and not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text}")
    return value


def positive_int(text: str) -> int:
    """argparse type: an integer of at least 1."""
    value = int(_number(text, int))
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def non_negative_int(text: str) -> int:
    """argparse type: an integer of at least 0."""
    value = int(_number(text, int))
    if value < 0:
        raise argparse.ArgumentTypeError(f"must not be negative, got {value}")
    return value


def positive_float(text: str) -> float:
    """argparse type: a finite number above 0."""
    value = float(_number(text, float))
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


def non_negative_float(text: str) -> float:
    """argparse type: a finite number of at least 0."""
    value = float(_number(text, float))
    if value < 0:
        raise argparse.ArgumentTypeError(f"must not be negative, got {text}")
    return value


def int_within(low: int, high: int) -> Callable[[str], int]:
    """argparse type factory: an integer within ``[low, high]``."""
    def check(text: str) -> int:
        value = int(_number(text, int))
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be within [{low}, {high}], got {value}")
        return value
    check.__name__ = f"int in [{low}, {high}]"
    return check


def port(text: str) -> int:
    """argparse type: a TCP/UDP port number, 1 to 65535."""
    return int_within(1, 65535)(text)
