"""One live writer per output: a second run that would write the same report, recording or run
folder is refused before it touches anything.

A process claims an output by holding an exclusive ``flock`` on a hidden lock file beside it
(``.NAME.lock``), which also names the holder. The kernel drops the lock when the holder dies,
however it dies, so a crashed run never blocks the next one; the lock works between processes
in different containers that share the folder through a bind mount. A child started by the
claimer writes under its parent's claim: the claimed paths are passed down in
``ACS_OUTPUT_CLAIMS``.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import socket
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from types import TracebackType

CLAIMS_VARIABLE = "ACS_OUTPUT_CLAIMS"
"""The outputs this process's ancestors hold (paths joined with ``os.pathsep``)."""


class OutputInUseError(RuntimeError):
    """Another live run writes this output."""


def lock_path(output: Path) -> Path:
    """The lock file of ``output``: ``.NAME.lock`` in the same folder."""
    return output.with_name(f".{output.name}.lock")


def _inherited() -> set[str]:
    return {p for p in os.environ.get(CLAIMS_VARIABLE, "").split(os.pathsep) if p}


class OutputClaim:
    """An exclusive claim on one output path, held until :meth:`release` or process exit."""

    def __init__(self, output: Path, fd: int | None) -> None:
        self.output = output
        self._fd = fd

    def release(self) -> None:
        """Give the output up (removing the lock file); safe to call twice."""
        if self._fd is None:
            return
        with contextlib.suppress(OSError):
            os.unlink(lock_path(self.output))
        os.close(self._fd)
        self._fd = None
        remaining = _inherited() - {str(self.output)}
        os.environ[CLAIMS_VARIABLE] = os.pathsep.join(sorted(remaining))

    def __enter__(self) -> OutputClaim:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.release()


def _holder(lock: Path) -> str:
    with contextlib.suppress(OSError):
        text = lock.read_text().strip()
        if text:
            return text
    return "a process that has not written its name yet"


def claim_output(output: Path | str) -> OutputClaim:
    """Claim ``output`` (a file or a folder, which need not exist) for this process and its
    children; raises :class:`OutputInUseError`, naming the holder, when another live run
    holds it. A path an ancestor claimed is this process's already."""
    path = Path(os.path.abspath(output))
    if str(path) in _inherited():
        return OutputClaim(path, None)
    lock = lock_path(path)
    lock.parent.mkdir(parents=True, exist_ok=True)
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise OutputInUseError(
                f"{output} is being written by another live run ({_holder(lock)}); stop that "
                "run or give this one another --out (under compose or acs-up: "
                "ACS_RUN_NAME=NAME)") from None
        try:
            same = os.fstat(fd).st_ino == os.stat(lock).st_ino
        except FileNotFoundError:
            same = False   # the last holder removed it between our open and our lock
        if same:
            break
        os.close(fd)
    os.ftruncate(fd, 0)
    os.write(fd, f"pid {os.getpid()} on {socket.gethostname()}\n".encode())
    os.environ[CLAIMS_VARIABLE] = os.pathsep.join(sorted(_inherited() | {str(path)}))
    return OutputClaim(path, fd)


def claim_outputs(*outputs: Path | str | None) -> contextlib.ExitStack:
    """Claim every output that is not None (see :func:`claim_output`), all or none: a stack
    that releases them on exit."""
    stack = contextlib.ExitStack()
    try:
        for output in outputs:
            if output is not None:
                stack.enter_context(claim_output(output))
    except BaseException:
        stack.close()
        raise
    return stack


def run_claiming(command: str, outputs: Sequence[Path | str | None],
                 body: Callable[[], int]) -> int:
    """``body()`` with every output claimed (:func:`claim_outputs`), its exit status; 2, with
    ``command: error: ...`` on stderr, when another live run holds one of them."""
    try:
        claims = claim_outputs(*outputs)
    except OutputInUseError as exc:
        print(f"{command}: error: {exc}", file=sys.stderr)
        return 2
    with claims:
        return body()
