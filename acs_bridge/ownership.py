"""One owner per UAV: the first agent whose command for a UAV is accepted owns it.

An agent keeps all its UAVs while it commands any of them: each accepted command renews the
agent's lease of ``lease_s`` seconds (``acs-server --lease``, in ``info.lease_s``), for every
UAV it owns, not only those the command named. A command from another agent for a UAV whose
owner's lease is still running is refused with ``owner_conflict``
(an ``error`` to the refused agent and an ``owner_conflict`` event in the next frame, which
the owner sees too). Once the owner has been silent for a lease, the next agent to command
the UAV takes it over. With ``shared_control`` (``acs-server --shared-control``) nobody owns
anything and any agent may command any UAV, as in protocol version 1.

Agents are known by the ``<agent>`` chunk of their command key, so an agent restarted under
the same id keeps its UAVs.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

log = logging.getLogger("acs.host")

DEFAULT_LEASE_S = 3.0
"""Seconds an owner keeps its UAVs after its last accepted command (``--lease``)."""


@dataclass(frozen=True)
class Conflict:
    """A refused claim: ``uavs`` belong to ``owner``."""

    owner: str
    """The agent that owns them."""
    uavs: tuple[str, ...]
    """The UAVs of the claim that ``owner`` holds."""


class OwnerBook:
    """Who owns which UAV, and until when."""

    def __init__(self, lease_s: float = DEFAULT_LEASE_S, shared: bool = False) -> None:
        if not lease_s > 0:
            raise ValueError(f"lease_s must be positive, got {lease_s}")
        self.lease_s, self.shared = lease_s, shared
        self._owner: dict[str, str] = {}
        """UAV -> the agent that owns it."""
        self._last: dict[str, float] = {}
        """Agent -> when its last command was accepted (its lease runs from there)."""
        self.conflicts = 0
        """Claims refused so far."""

    def check(self, agent: str, uavs: Sequence[str], now: float) -> Conflict | None:
        """The conflict a command of ``agent`` for ``uavs`` at time ``now`` meets, or None."""
        if self.shared:
            return None
        taken = [(uav, owner) for uav in uavs
                 if (owner := self._owner.get(uav)) is not None and owner != agent
                 and now - self._last[owner] < self.lease_s]
        if not taken:
            return None
        self.conflicts += 1
        return Conflict(owner=taken[0][1], uavs=tuple(u for u, o in taken if o == taken[0][1]))

    def claim(self, agent: str, uavs: Sequence[str], now: float) -> None:
        """``agent``'s command for ``uavs`` was accepted at ``now``: it owns them (renewed)."""
        if self.shared:
            return
        for uav in uavs:
            owner = self._owner.get(uav)
            if owner is not None and owner != agent:
                log.info("%s now commands %s (%s was silent for %.1fs)", agent, uav, owner,
                         now - self._last[owner])
            self._owner[uav] = agent
        self._last[agent] = now

    def owners(self) -> dict[str, str]:
        """UAV -> its owner's agent id (expired leases included)."""
        return dict(self._owner)
