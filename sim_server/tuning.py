"""Tuning for large batches: what counts as large, and the process-wide allocator setting.

:func:`keep_freed_memory` changes the C allocator for the whole process, so only entry points
call it (``acs-server``'s ``main``, the benchmarks), never a library constructor or factory.
"""

from __future__ import annotations

import ctypes

LARGE_BATCH_UAVS = 512
"""From this many UAVs (K x N) on a batch is large: entry points call
:func:`keep_freed_memory`, and the engine computes UAV geodesy on a helper thread."""

_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD, _M_MMAP_MAX = -1, -3, -4  # glibc mallopt() parameters


def keep_freed_memory(mmap_threshold: int = 32 << 20, trim_threshold: int = 256 << 20) -> bool:
    """Ask glibc to keep freed memory for reuse instead of handing it back to the kernel.

    A large batch allocates about a megabyte of fresh result arrays per step; with glibc's
    default, adaptive thresholds those pages go back to the kernel and every step pays a page
    fault per 4 KiB on first touch, about a third of a K=1024 step on a VM. Raising the mmap
    and trim thresholds makes the heap keep them. glibc caps the mmap threshold at 32 MiB, and
    a block above it would still get fresh pages every time (a 37 MB frame of 4096 worlds x 16
    UAVs took 38-48 ms to encode, 9-14 ms once such blocks come from the heap too), so glibc
    is also told to map no block of its own (``M_MMAP_MAX`` 0). Process-wide, affects only
    memory reuse, never a value; returns False where mallopt is unavailable (not glibc).
    """
    try:
        libc = ctypes.CDLL(None)
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    return bool(mallopt(_M_MMAP_THRESHOLD, mmap_threshold)
                and mallopt(_M_TRIM_THRESHOLD, trim_threshold) and mallopt(_M_MMAP_MAX, 0))
