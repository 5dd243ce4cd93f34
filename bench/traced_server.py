"""``python -m apps.server`` with the phase marks of :mod:`bench.tracing` (for
:mod:`bench.lockstep_budget`): ``python -m bench.traced_server MARKS.npz SERVER-ARGS...``.

The marks are written to ``MARKS.npz`` when the server stops (SIGTERM ends it cleanly).
"""

from __future__ import annotations

import runpy
import sys

from bench.tracing import SERVER_MARKS, Tracer


def main(argv: list[str] | None = None) -> int:
    """Serve as ``acs-server`` would, with the server's marks taken; write them at the end."""
    args = sys.argv[1:] if argv is None else argv
    if not args or not args[0].endswith(".npz"):
        print("usage: python -m bench.traced_server MARKS.npz [acs-server options]",
              file=sys.stderr)
        return 2
    tracer = Tracer()
    tracer.install(SERVER_MARKS)
    sys.argv = ["acs-server", *args[1:]]
    try:   # run as a command (by name, after the wrapping), as acs-server runs it
        runpy.run_module("apps.server", run_name="__main__", alter_sys=True)
    except SystemExit as done:
        return done.code if isinstance(done.code, int) else 1
    finally:
        tracer.save(args[0])
    return 0


if __name__ == "__main__":
    sys.exit(main())
