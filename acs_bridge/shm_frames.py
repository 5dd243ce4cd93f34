"""Large frames through Zenoh shared memory between processes on one host.

A :class:`FramePublisher` wraps a Zenoh publisher. A payload of at least
:data:`SHM_THRESHOLD` bytes is copied into a buffer of a :class:`ShmPool` (a Zenoh
``ShmProvider`` created on the first such payload, sized for :data:`POOL_FRAMES` of them) and
put as that buffer; a smaller payload, or any payload once shared memory is unavailable, is
put as plain bytes. The bytes are the same either way (the msgpack of docs/protocol.md):
shared memory only changes how they travel. Zenoh hands a peer that cannot use the segment a
plain copy over the link: a session with ``transport/shared_memory/enabled`` false (tested),
or a peer on another host (Zenoh probes for shared memory when a session opens), so remote
peers and foreign clients see nothing new.

What zenoh-python 1.10 allows, and so what this module does:

- a ``ZShmMut`` takes only ``bytes`` or ``bytearray`` slices (it offers no writable buffer),
  so a payload is encoded first and then copied once into shared memory; msgpack cannot
  encode into the segment directly;
- ``ZBytes`` and ``ZShm`` offer no buffer view either, so a receiver reads a payload with one
  copy, ``to_bytes()``, whichever way it came (:func:`payload_bytes`);
  :func:`came_through_shm` says which way that was;
- shared memory is on by default (``transport/shared_memory/enabled``), and Zenoh already
  copies plain payloads of 3 KB or more into a pool of its own (``transport_optimization``)
  once that pool is up; a payload put from a :class:`ShmPool` skips that copy.

Shared memory is never needed: if the provider cannot be created the publisher logs it once
and puts plain bytes from then on; if the pool is full (subscribers still hold its buffers)
that payload goes as plain bytes, logged once.
"""

from __future__ import annotations

import json
import logging

import zenoh
from zenoh import shm

from acs_bridge.zenoh_config import ZenohOptions

log = logging.getLogger("acs.shm")

SHM_THRESHOLD = 64 * 1024
"""Bytes from which a payload is put through shared memory (smaller ones as plain bytes).

Below this the copy into the segment and the buffer bookkeeping cost about what the network
path costs; a 4-UAV frame of one world is ~2.5 KB, one of 1024 worlds ~1.55 MB."""

POOL_FRAMES = 8
"""Payloads of the first large size the pool holds at once. A buffer comes back to the pool
some time after its subscribers have read it, not at once: in lockstep at K = 1024 (one
frame in flight at a time) a pool of 4 found no free buffer for 7 of 300 frames, one of 8
for 2 of 600 (those went as plain bytes)."""

POOL_HEADROOM = 1.5
"""Each of the :data:`POOL_FRAMES` slots is this many times the first large payload, so that
slightly larger frames (more events) still fit."""

SHM_ENABLED_KEY = "transport/shared_memory/enabled"
"""The Zenoh config key that turns shared memory on or off for a session (on by default)."""


def shm_enabled(config: zenoh.Config) -> bool:
    """Whether ``config`` leaves Zenoh's shared memory on (:data:`SHM_ENABLED_KEY`)."""
    try:
        return bool(json.loads(config.get_json(SHM_ENABLED_KEY)))
    except (zenoh.ZError, ValueError):
        return False


def shm_enabled_for(options: ZenohOptions | None) -> bool:
    """Whether a session opened with ``options`` (file and overrides) has shared memory on."""
    options = options or ZenohOptions()
    config = options.load()
    options.apply_overrides(config)
    return shm_enabled(config)


def pool_bytes(size: int, frames: int = POOL_FRAMES, headroom: float = POOL_HEADROOM) -> int:
    """Size of a pool for ``frames`` payloads of about ``size`` bytes."""
    return int(frames * size * headroom)


def payload_bytes(sample: zenoh.Sample) -> bytes:
    """The payload of ``sample`` as ``bytes`` for msgpack: one copy, from shared memory or
    from Zenoh's receive buffer (zenoh-python 1.10 gives no buffer view to decode in place)."""
    return sample.payload.to_bytes()


def came_through_shm(sample: zenoh.Sample) -> bool:
    """Whether ``sample``'s payload arrived in a shared-memory buffer (not over the link)."""
    return sample.payload.as_shm() is not None


class ShmPool:
    """Copies payloads into buffers of one lazily created Zenoh ``ShmProvider``.

    ``enabled=False`` (shared memory off in the session's config) makes :meth:`wrap` return
    every payload unchanged, so no frame is ever written to ``/dev/shm``. One thread at a time
    (the host's publishing thread).
    """

    def __init__(self, threshold: int = SHM_THRESHOLD, frames: int = POOL_FRAMES,
                 enabled: bool = True) -> None:
        if threshold < 1 or frames < 1:
            raise ValueError("threshold and frames must be at least 1")
        self.threshold, self.frames, self.enabled = threshold, frames, enabled
        self._provider: shm.ShmProvider | None = None
        self.capacity = 0
        """Bytes of the pool (0 until the first large payload creates it)."""
        self.shared = 0
        """Payloads put through shared memory."""
        self.plain = 0
        """Payloads put as plain bytes (small, shared memory off or unavailable, pool full)."""
        self.full = 0
        """Large payloads put as plain bytes because no buffer was free."""
        self._warned_full = False

    def wrap(self, payload: bytes) -> zenoh.ZBytes | bytes:
        """``payload`` copied into a shared-memory buffer, or ``payload`` itself when it is
        small or no buffer can be had (never raises for lack of shared memory)."""
        buffer = self._alloc(len(payload)) if self._wanted(len(payload)) else None
        if buffer is None:
            self.plain += 1
            return payload
        buffer[:] = payload
        self.shared += 1
        return zenoh.ZBytes(buffer)

    def _wanted(self, size: int) -> bool:
        return self.enabled and size >= self.threshold

    def _alloc(self, size: int) -> shm.ZShmMut | None:
        provider = self._provider or self._create(size)
        if provider is None:
            return None
        try:
            return provider.alloc(size, policy=shm.GarbageCollect(alt_policy=shm.Defragment()))
        except zenoh.ZError as exc:
            self._on_full(size, exc)
            return None

    def _create(self, size: int) -> shm.ShmProvider | None:
        capacity = pool_bytes(size, self.frames)
        try:
            self._provider = shm.ShmProvider.default_backend(capacity)
        except zenoh.ZError as exc:
            self.enabled = False
            log.warning("no shared memory for frames (%s); publishing them as plain bytes",
                        exc)
            return None
        self.capacity = capacity
        log.debug("shared-memory pool of %d bytes for payloads of %d bytes", capacity, size)
        return self._provider

    def _on_full(self, size: int, exc: zenoh.ZError) -> None:
        self.full += 1
        if not self._warned_full:
            self._warned_full = True
            log.warning("shared-memory pool of %d bytes has no room for a %d-byte payload "
                        "(%s); such payloads go as plain bytes (logged once)", self.capacity,
                        size, exc)


class FramePublisher:
    """A Zenoh publisher whose large payloads go through a :class:`ShmPool`."""

    def __init__(self, publisher: zenoh.Publisher, threshold: int = SHM_THRESHOLD,
                 frames: int = POOL_FRAMES, enabled: bool = True) -> None:
        self.publisher = publisher
        self.pool = ShmPool(threshold, frames, enabled)

    def put(self, payload: bytes) -> zenoh.ZBytes | bytes:
        """Publish ``payload``; returns what was put, which another publisher may put too
        (a shared-memory buffer is shared, not copied again)."""
        data = self.pool.wrap(payload)
        self.publisher.put(data)
        return data

    def undeclare(self) -> None:
        """Undeclare the wrapped publisher."""
        self.publisher.undeclare()
