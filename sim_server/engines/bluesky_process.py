"""Start, watch and stop a headless BlueSky server in its own process, on loopback only.

:func:`launch` makes a private working directory (BlueSky writes its settings, ``output/``
logs, ``cache/`` and ``scenario/`` folders there, and reads its plugins from it; its HOME is
pointed there too, so nothing lands in the caller's cwd or home), writes a settings file
(two free loopback ports, discovery off, one sim node, ``simdt``, our plugin enabled), copies
:mod:`sim_server.engines.bluesky_plugin` into ``plugins/acslockstep.py`` and starts

    python -m sim_server.engines.bluesky_process --workdir DIR --configfile DIR/settings.cfg

which is BlueSky's own headless server (``bluesky.init(mode="server")`` + ``server.run()``,
what ``bluesky --headless`` runs) with two changes: its sockets bind ``127.0.0.1`` instead of
every interface, and UDP discovery stays off (``--headless`` would turn it on). That server
spawns the sim node (``python -m bluesky --sim``), which connects to it on loopback.

No process is orphaned: the server runs in a session of its own and :meth:`BlueskyProcess.stop`
ends that whole process group (SIGTERM, then SIGKILL); the server and its node get SIGTERM if
their parent dies (Linux parent-death signal), and the server stops its node when it gets one.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from acs_bridge.child import start
from sim_server.engines.bluesky_link import SERVER_ENV, SIM_DT_S, BlueskyError

PLUGIN_NAME = "acslockstep"
"""The plugin's module name in BlueSky's plugin folder (its ``plugin_name`` is upper case)."""
STOP_GRACE_S = 3.0
"""How long BlueSky gets to exit after SIGTERM before the group is killed."""
CACHE_ENV = "ACS_BLUESKY_CACHE"
"""Folder for BlueSky's cache, kept between runs (see :func:`cache_dir`)."""
REMOVE_MARKER = ".remove-on-exit"
"""In a working directory :func:`launch` made: whoever stops BlueSky last removes it."""
LOG_TAIL = 1500
"""Characters of BlueSky's output quoted in an error."""


def free_ports(count: int) -> list[int]:
    """``count`` distinct TCP ports free on 127.0.0.1 now."""
    socks = []
    try:
        for _ in range(count):
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            s.bind(("127.0.0.1", 0))
            socks.append(s)
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def default_settings() -> str:
    """BlueSky's default settings file (from the installed package), as text."""
    import importlib.util

    spec = importlib.util.find_spec("bluesky")
    if spec is None or not spec.submodule_search_locations:
        raise ImportError("the bluesky engine needs BlueSky: pip install bluesky-simulator")
    return (Path(spec.submodule_search_locations[0]) / "resources" / "default.cfg").read_text()


def cache_dir() -> Path:
    """Where BlueSky keeps its navigation-data cache between runs (``ACS_BLUESKY_CACHE``, by
    default a folder of this user's in the temporary directory): building it takes BlueSky
    seconds at every start otherwise."""
    default = Path(tempfile.gettempdir()) / f"acs-bluesky-cache-{os.getuid()}"
    path = Path(os.environ.get(CACHE_ENV) or default)
    path.mkdir(parents=True, exist_ok=True)
    return path


def write_workdir(workdir: Path, recv_port: int, send_port: int, simdt: float) -> Path:
    """Populate ``workdir`` (settings, plugin); return the settings file."""
    for sub in ("plugins", "scenario", "output", "cache"):
        (workdir / sub).mkdir(parents=True, exist_ok=True)
    shutil.copyfile(Path(__file__).with_name("bluesky_plugin.py"),
                    workdir / "plugins" / f"{PLUGIN_NAME}.py")
    config = workdir / "settings.cfg"
    config.write_text(default_settings() + f"""
# --- written by sim_server.engines.bluesky_process (the gateway's bluesky engine) ---
recv_port = {recv_port}
send_port = {send_port}
enable_discovery = False
max_nnodes = 1
simdt = {simdt!r}
performance_model = 'openap'
enabled_plugins = ['{PLUGIN_NAME}']
cache_path = {str(cache_dir())!r}
""")
    return config


class BlueskyProcess:
    """A BlueSky server (and its sim node) started by :func:`launch`."""

    def __init__(self, popen: subprocess.Popen, workdir: Path, recv_port: int,
                 send_port: int, owns_workdir: bool) -> None:
        self.popen = popen
        self.workdir = workdir
        self.recv_port, self.send_port = recv_port, send_port
        self.owns_workdir = owns_workdir
        self.started = time.monotonic()

    @property
    def log(self) -> Path:
        """BlueSky's stdout and stderr."""
        return self.workdir / "bluesky.log"

    def log_tail(self) -> str:
        """The end of BlueSky's output, for error messages."""
        with contextlib.suppress(OSError):
            return self.log.read_text(errors="replace")[-LOG_TAIL:]
        return ""

    def check_alive(self) -> None:
        """Raise :class:`BlueskyError` if the server process has exited."""
        code = self.popen.poll()
        if code is not None:
            raise BlueskyError(f"the BlueSky server process exited with status {code}; its "
                               f"output ends:\n{self.log_tail()}")

    def pids(self) -> list[int]:
        """Process ids of the server and every process of its group (its sim node), running."""
        return [self.popen.pid, *_group_members(self.popen.pid)] if self.popen.poll() is None \
            else _group_members(self.popen.pid)

    def stop(self) -> None:
        """End the server's whole process group (server and sim node), then clean up."""
        pgid = self.popen.pid  # the server leads its own session and group
        for sig, wait in ((signal.SIGTERM, STOP_GRACE_S), (signal.SIGKILL, 5.0)):
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(pgid, signal.SIGCONT)  # a stopped (hung) process acts on SIGTERM
                os.killpg(pgid, sig)
            deadline = time.monotonic() + wait
            while time.monotonic() < deadline and _group_alive(pgid):
                with contextlib.suppress(subprocess.TimeoutExpired):
                    self.popen.wait(timeout=0.05)
            if not _group_alive(pgid):
                break
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.popen.wait(timeout=1.0)
        if self.owns_workdir:
            shutil.rmtree(self.workdir, ignore_errors=True)


def _group_members(pgid: int) -> list[int]:
    """Live (not zombie) processes of group ``pgid`` other than its leader (Linux /proc)."""
    members = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        with contextlib.suppress(OSError, ValueError, IndexError):
            fields = stat.read_text().rsplit(")", 1)[1].split()
            pid = int(stat.parent.name)
            if int(fields[2]) == pgid and fields[0] != "Z" and pid != pgid:
                members.append(pid)
    return members


def _group_alive(pgid: int) -> bool:
    """Whether any process of group ``pgid`` is still there (zombies aside)."""
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    if _group_members(pgid):
        return True
    with contextlib.suppress(OSError, IndexError):
        return Path(f"/proc/{pgid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    return False


def launch(simdt: float, workdir: Path | None = None) -> BlueskyProcess:
    """Start a loopback-only headless BlueSky server in ``workdir`` (default: a fresh
    temporary directory, removed by :meth:`BlueskyProcess.stop`)."""
    default_settings()  # fail early and clearly if BlueSky is not installed
    owns = workdir is None
    workdir = Path(tempfile.mkdtemp(prefix="acs-bluesky-")) if workdir is None else workdir
    recv_port, send_port = free_ports(2)
    config = write_workdir(workdir, recv_port, send_port, simdt)
    if owns:
        (workdir / REMOVE_MARKER).touch()
    env = {**os.environ, "HOME": str(workdir), "XDG_CACHE_HOME": str(workdir / "cache"),
           "MPLCONFIGDIR": str(workdir / "cache"), "PYTHONDONTWRITEBYTECODE": "1"}
    with open(workdir / "bluesky.log", "wb") as log:
        popen = start([sys.executable, "-m", "sim_server.engines.bluesky_process",
                       "--workdir", str(workdir), "--configfile", str(config)],
                      cwd=workdir, env=env, stdin=subprocess.DEVNULL, stdout=log,
                      stderr=subprocess.STDOUT, start_new_session=True)
    return BlueskyProcess(popen, workdir, recv_port, send_port, owns)


# -- the server process ------------------------------------------------------------------------

def _die_with_parent() -> None:
    with contextlib.suppress(OSError, AttributeError):
        import ctypes
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


def serve(workdir: str, configfile: str) -> int:
    """Run BlueSky's headless server bound to loopback, without discovery."""
    import zmq

    bind = zmq.Socket.bind

    def loopback_bind(self, addr: str):  # BlueSky binds tcp://*:PORT
        return bind(self, addr.replace("tcp://*:", "tcp://127.0.0.1:"))

    zmq.Socket.bind = loopback_bind
    popen = subprocess.Popen

    def node_popen(*args, **kwargs):  # the sim node dies with this server
        kwargs.setdefault("preexec_fn", _die_with_parent)
        return popen(*args, **kwargs)

    subprocess.Popen = node_popen
    import bluesky as bs

    bs.init(mode="server", discoverable=False, configfile=configfile, workdir=workdir)

    def stop(*_: object) -> None:  # BlueSky's own handler waits for a message to quit
        for node in list(bs.server.spawned_processes.values()):
            with contextlib.suppress(OSError):
                node.terminate()
        for node in list(bs.server.spawned_processes.values()):
            try:
                node.wait(timeout=STOP_GRACE_S)
            except subprocess.TimeoutExpired:
                node.kill()
        if (Path(workdir) / REMOVE_MARKER).exists():  # the launcher's parent died first
            shutil.rmtree(workdir, ignore_errors=True)
        os._exit(0)

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    bs.server.run()
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m sim_server.engines.bluesky_process``: a BlueSky server for the bluesky
    engine to connect to (it prints the ``ACS_BLUESKY_SERVER=...`` line to export), so that
    servers started later skip BlueSky's start-up; with ``--configfile`` (the launcher's
    form) it serves that prepared working directory."""
    p = argparse.ArgumentParser(description="BlueSky's headless server on loopback only, "
                                "with the gateway's ACSLOCKSTEP plugin")
    p.add_argument("--workdir", help="BlueSky's working directory (default: a fresh "
                   "temporary one)")
    p.add_argument("--configfile", help="settings file already written into --workdir "
                   "(the bluesky engine's launcher)")
    args = p.parse_args(argv)
    if args.configfile:
        if not args.workdir:
            p.error("--configfile needs --workdir")
        return serve(args.workdir, args.configfile)
    try:
        default_settings()
    except ImportError as exc:
        print(f"bluesky_process: error: {exc}", file=sys.stderr)
        return 2
    workdir = Path(args.workdir or tempfile.mkdtemp(prefix="acs-bluesky-"))
    recv_port, send_port = free_ports(2)
    config = write_workdir(workdir, recv_port, send_port, SIM_DT_S)
    os.environ.update(HOME=str(workdir), XDG_CACHE_HOME=str(workdir / "cache"),
                      MPLCONFIGDIR=str(workdir / "cache"))
    os.chdir(workdir)
    print(f"{SERVER_ENV}=127.0.0.1:{recv_port}:{send_port}", flush=True)
    return serve(str(workdir), str(config))


if __name__ == "__main__":
    sys.exit(main())
