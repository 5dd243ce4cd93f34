"""Fault injection for the exit-code and orphan tests: broken checkpoints, process trees.

- :func:`flip_weight_bytes` flips bytes inside the largest tensor of a checkpoint archive,
  where ``torch.load`` does not notice (no CRC is checked on tensor data).
- :func:`nan_checkpoint` writes a valid checkpoint (good sidecar) whose actors output NaN.
- :func:`descendants` lists a process's children, grandchildren, ... (from ``/proc``);
  :func:`wait_gone` waits (on pidfds) until given pids are gone, with a deadline.
"""

from __future__ import annotations

import io
import os
import select
import shutil
import struct
import time
import zipfile
from pathlib import Path

import numpy as np

from agents.learn.checkpoint import load_checkpoint, save_checkpoint, sidecar_path

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "policies" / "wargame3-maddpg" / "policy.pt"
"""A small shipped checkpoint for the 3-UAV wargame."""


def copy_checkpoint(src: Path, dst: Path) -> Path:
    """Copy a checkpoint and its sidecar; returns ``dst``."""
    dst.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(src, dst)
    shutil.copy(sidecar_path(src), sidecar_path(dst))
    return dst


def flip_weight_bytes(path: Path, count: int = 8) -> None:
    """Invert ``count`` bytes in the middle of the archive's largest stored record."""
    data = bytearray(path.read_bytes())
    record = max(zipfile.ZipFile(io.BytesIO(bytes(data))).infolist(),
                 key=lambda i: i.file_size)
    name_len, extra_len = struct.unpack("<HH", data[record.header_offset + 26:
                                                    record.header_offset + 30])
    start = record.header_offset + 30 + name_len + extra_len + record.file_size // 2
    for i in range(start, start + count):
        data[i] ^= 0xFF
    path.write_bytes(bytes(data))


def nan_checkpoint(src: Path, dst: Path) -> Path:
    """A copy of checkpoint ``src`` at ``dst`` whose actor weights are all NaN (properly
    saved: its sidecar matches, so it loads, and its policy outputs NaN)."""
    ckpt = load_checkpoint(src)
    arrays = ckpt.learner.actor_arrays()
    ckpt.learner.load_actor_arrays({k: np.full_like(v, np.nan) for k, v in arrays.items()})
    return save_checkpoint(dst, ckpt.learner, ckpt.hparams, ckpt.meta)


def _children(pid: int) -> list[int]:
    out: list[int] = []
    try:
        tasks = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return out
    for task in tasks:
        try:
            out += [int(c) for c in Path(f"/proc/{pid}/task/{task}/children").read_text().split()]
        except OSError:
            continue
    return out


def descendants(pid: int) -> dict[int, str]:
    """Every living descendant of ``pid``: pid -> command line (Linux ``/proc``)."""
    found: dict[int, str] = {}
    todo = _children(pid)
    while todo:
        child = todo.pop()
        if child in found:
            continue
        try:
            found[child] = Path(f"/proc/{child}/cmdline").read_bytes().replace(b"\0", b" ") \
                .decode(errors="replace").strip()
        except OSError:
            continue
        todo += _children(child)
    return found


def alive(pid: int) -> bool:
    """Whether ``pid`` is a running process (a zombie counts as gone)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"


def wait_gone(pids: list[int], timeout_s: float) -> list[int]:
    """Wait until every pid has exited or ``timeout_s`` passes; the pids still alive.

    Waits on each process's pidfd, which becomes readable when the process exits (a zombie
    counts as gone, as in :func:`alive`), so no polling interval is guessed."""
    deadline = time.monotonic() + timeout_s
    fds: list[int] = []
    for pid in pids:
        try:
            fds.append(os.pidfd_open(pid))
        except ProcessLookupError:
            continue    # already gone
    try:
        poller = select.poll()
        for fd in fds:
            poller.register(fd, select.POLLIN)
        pending = set(fds)
        while pending and (left_s := deadline - time.monotonic()) > 0:
            for fd, _ in poller.poll(left_s * 1000):
                poller.unregister(fd)
                pending.discard(fd)
    finally:
        for fd in fds:
            os.close(fd)
    return [p for p in pids if alive(p)]


def wait_descendants(pid: int, names: list[str], timeout_s: float) -> dict[int, str]:
    """Poll until ``pid`` has a descendant whose command line contains each of ``names``;
    returns them all (raises ``AssertionError`` after ``timeout_s``)."""
    deadline = time.monotonic() + timeout_s
    while True:
        found = descendants(pid)
        if all(any(n in cmd for cmd in found.values()) for n in names):
            return found
        assert time.monotonic() < deadline, f"no {names} under {pid} within {timeout_s}s: {found}"
        time.sleep(0.05)
