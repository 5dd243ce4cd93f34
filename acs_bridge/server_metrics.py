"""The metrics ``acs-server --metrics`` serves, declared with their help texts; the host
(:class:`~acs_bridge.host.Host`) keeps them up to date."""

from __future__ import annotations

from acs_bridge.metrics import Metrics


def server_metrics(worlds: int, uavs: int) -> Metrics:
    """The server's metrics, declared (:class:`Host` keeps them up to date)."""
    metrics = Metrics()
    for name, kind, text in (
            ("acs_server_ticks_total", "counter", "Steps taken (every world at once)."),
            ("acs_server_step_seconds", "histogram", "Time of one engine step, seconds."),
            ("acs_server_frames_published_total", "counter", "Frames published."),
            ("acs_server_frame_bytes_total", "counter", "Bytes of the frames published."),
            ("acs_server_commands_accepted_total", "counter", "Commands staged."),
            ("acs_server_commands_shed_total", "counter",
             "Commands dropped before queueing: their sender had too many waiting."),
            ("acs_server_refused_total", "counter", "Messages refused, by error code."),
            ("acs_server_command_timeouts_total", "counter",
             "Lockstep ticks stepped on held commands after the command timeout."),
            ("acs_server_history_queries_total", "counter", "History queries answered."),
            ("acs_server_history_bytes_total", "counter", "Bytes of the history replies sent."),
            ("acs_server_history_refused_total", "counter",
             "History queries refused busy: their client had too many waiting."),
            ("acs_server_duplicate_agents_total", "counter",
             "Second Zenoh sessions seen claiming an agent id."),
            ("acs_server_owners", "gauge", "UAVs that have an owner (expired leases too)."),
            ("acs_server_worlds", "gauge", "Worlds stepped together."),
            ("acs_server_uavs", "gauge", "UAVs per world.")):
        metrics.describe(name, kind, text)
    metrics.set("acs_server_worlds", worlds)
    metrics.set("acs_server_uavs", uavs)
    return metrics
