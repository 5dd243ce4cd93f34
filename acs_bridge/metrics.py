"""A Prometheus metrics endpoint: counters, gauges and histograms in the text exposition
format, served over HTTP on ``/metrics`` from a thread of its own.

A process keeps one :class:`Metrics`; its owners add to it (thread-safe, a few hundred
nanoseconds an update) and :func:`serve_metrics` answers scrapes with its current values.
Off unless asked for (``acs-server --metrics``, ``acs-trainer --metrics``), and bound to
loopback unless an address says otherwise: the figures say how busy a deployment is, which
is nobody else's business.
"""

from __future__ import annotations

import math
import sys
import threading
from collections.abc import Sequence
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

CONTENT_TYPE = "text/plain; version=0.0.4; charset=utf-8"
"""The Prometheus text exposition format."""
DEFAULT_HOST = "127.0.0.1"
"""Where ``--metrics PORT`` listens without a host."""
TICK_BUCKETS_S = (0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.25, 0.5, 1.0)
"""Upper bounds (seconds) of the step-time histogram's buckets."""


def _labels(labels: dict[str, str]) -> str:
    if not labels:
        return ""
    inner = ",".join(f'{k}="{_escape(v)}"' for k, v in sorted(labels.items()))
    return "{" + inner + "}"


def _escape(value: str) -> str:
    return value.replace("\\", "\\\\").replace("\n", "\\n").replace('"', '\\"')


def _number(value: float) -> str:
    if math.isinf(value):
        return "+Inf" if value > 0 else "-Inf"
    return repr(float(value)) if not float(value).is_integer() else str(int(value))


class Metrics:
    """The metrics of one process, by name: counters and gauges (optionally labelled) and
    histograms, each with its help text."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._help: dict[str, tuple[str, str]] = {}
        self._values: dict[str, dict[tuple[tuple[str, str], ...], float]] = {}
        self._histograms: dict[str, tuple[Sequence[float], list[int], list[float]]] = {}

    def describe(self, name: str, kind: str, help_text: str,
                 buckets: Sequence[float] = TICK_BUCKETS_S) -> None:
        """Declare metric ``name`` of ``kind`` (counter, gauge or histogram)."""
        if kind not in ("counter", "gauge", "histogram"):
            raise ValueError(f"unknown metric kind {kind!r}")
        with self._lock:
            self._help[name] = (kind, help_text)
            if kind == "histogram":
                self._histograms[name] = (tuple(buckets), [0] * (len(buckets) + 1), [0.0])
            else:
                self._values.setdefault(name, {})

    def add(self, name: str, amount: float = 1.0, **labels: str) -> None:
        """Add ``amount`` to counter (or gauge) ``name`` with ``labels``."""
        key = tuple(sorted(labels.items()))
        with self._lock:
            series = self._values[name]
            series[key] = series.get(key, 0.0) + amount

    def set(self, name: str, value: float, **labels: str) -> None:
        """Set gauge ``name`` with ``labels`` to ``value``."""
        with self._lock:
            self._values[name][tuple(sorted(labels.items()))] = float(value)

    def observe(self, name: str, value: float) -> None:
        """Count ``value`` in histogram ``name``."""
        with self._lock:
            bounds, counts, total = self._histograms[name]
            index = next((i for i, bound in enumerate(bounds) if value <= bound), len(bounds))
            counts[index] += 1
            total[0] += value

    def value(self, name: str, **labels: str) -> float:
        """The current value of a counter or gauge series (0 if never set)."""
        with self._lock:
            return self._values[name].get(tuple(sorted(labels.items())), 0.0)

    def exposition(self) -> str:
        """Every metric in the Prometheus text format."""
        lines = []
        with self._lock:
            for name, (kind, help_text) in sorted(self._help.items()):
                lines += [f"# HELP {name} {help_text}", f"# TYPE {name} {kind}"]
                if kind == "histogram":
                    bounds, counts, total = self._histograms[name]
                    running = 0
                    for bound, count in zip((*bounds, math.inf), counts, strict=True):
                        running += count
                        lines.append(f'{name}_bucket{{le="{_number(bound)}"}} {running}')
                    lines += [f"{name}_sum {_number(total[0])}", f"{name}_count {running}"]
                    continue
                series = self._values[name] or {(): 0.0}
                lines += [f"{name}{_labels(dict(key))} {_number(v)}"
                          for key, v in sorted(series.items())]
        return "\n".join(lines) + "\n"


def parse_address(text: str) -> tuple[str, int]:
    """``PORT`` or ``HOST:PORT`` -> (host, port); ``ValueError`` for anything else."""
    host, _, port = text.rpartition(":")
    try:
        number = int(port)
    except ValueError:
        raise ValueError(f"metrics address {text!r} is not PORT or HOST:PORT") from None
    if not 0 < number < 65536:
        raise ValueError(f"metrics port {number} is not in 1..65535")
    return (host.strip("[]") or DEFAULT_HOST), number


def serve_metrics(metrics: Metrics, address: str) -> ThreadingHTTPServer:
    """Answer ``GET /metrics`` with ``metrics`` on ``address`` (``PORT`` or ``HOST:PORT``)
    from a daemon thread; ``OSError`` if the port cannot be bound. ``shutdown()`` stops it."""
    host, port = parse_address(address)

    class Handler(BaseHTTPRequestHandler):
        def do_GET(self) -> None:
            """Answer a scrape of /metrics (404 for any other path)."""
            if self.path.split("?", 1)[0] != "/metrics":
                self.send_error(404, "only /metrics is served here")
                return
            body = metrics.exposition().encode()
            self.send_response(200)
            self.send_header("Content-Type", CONTENT_TYPE)
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *args: object) -> None:
            """Scrapes are not logged (one every few seconds)."""

    server = ThreadingHTTPServer((host, port), Handler)
    server.daemon_threads = True
    threading.Thread(target=server.serve_forever, name="metrics", daemon=True).start()
    return server


def start_exporter(command: str, metrics: Metrics, address: str | None
                   ) -> ThreadingHTTPServer | None:
    """:func:`serve_metrics` for a command's ``--metrics`` (None when not given); a port that
    cannot be bound is said on stderr as ``COMMAND: error: ...`` and raises ``OSError``."""
    if address is None:
        return None
    try:
        return serve_metrics(metrics, address)
    except OSError as exc:
        print(f"{command}: error: cannot serve metrics on {address}: {exc}", file=sys.stderr)
        raise
