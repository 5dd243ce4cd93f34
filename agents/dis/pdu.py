"""Entity State PDUs built and serialised by the ``opendis`` package (IEEE 1278.1, DIS 7).

One PDU object per entity is made once, with everything that never changes (header,
entity id, force, type, dead reckoning, marking); each tick only its timestamp, location,
velocity and orientation are set before it is serialised. opendis 1.0 needs a few fields
set by hand (measured): the header's PDU type and family (its instances say 0,
and its own parser then returns None), ``pduStatus``, appearance and capabilities (their
defaults do not serialise), and ``length`` (never computed).

The timestamp is DIS's *relative* timestamp of the simulated time: ``time_s`` modulo an hour
in units of 3600 s / 2**31, with the low bit 0 (relative). It wraps after an hour of
simulated time, as every DIS timestamp does.
"""

from __future__ import annotations

import io
from collections.abc import Sequence

import numpy as np

from agents.dis import enums
from agents.dis.entities import Entity

try:
    from opendis.DataOutputStream import DataOutputStream
    from opendis.dis7 import (
        DeadReckoningParameters,
        EntityID,
        EntityMarking,
        EntityStatePdu,
        EntityType,
        EulerAngles,
        Vector3Double,
        Vector3Float,
    )
except ImportError as exc:  # pragma: no cover - depends on the environment
    raise ImportError("acs-dis needs the opendis package: pip install --no-deps opendis==1.0 "
                      "(docs/dis.md#install)") from exc

ENTITY_STATE_BYTES = 144
"""Length of an Entity State PDU without variable parameters (all of ours)."""
TIMESTAMP_UNITS_PER_HOUR = 2**31
"""DIS timestamp units in one hour."""


def dis_timestamp(time_s: float) -> int:
    """DIS relative timestamp of ``time_s`` seconds (position within the hour, low bit 0)."""
    units = int((time_s % 3600.0) / 3600.0 * TIMESTAMP_UNITS_PER_HOUR)
    return min(units, TIMESTAMP_UNITS_PER_HOUR - 1) << 1


def timestamp_seconds(timestamp: int) -> float:
    """Seconds past the hour of a DIS timestamp (inverse of :func:`dis_timestamp`)."""
    return (timestamp >> 1) * 3600.0 / TIMESTAMP_UNITS_PER_HOUR


def _template(entity: Entity, exercise: int, site: int, application: int) -> EntityStatePdu:
    pdu = EntityStatePdu()
    pdu.protocolVersion = enums.PROTOCOL_VERSION
    pdu.exerciseID = exercise
    pdu.pduType = enums.PDU_TYPE_ENTITY_STATE
    pdu.protocolFamily = enums.FAMILY_ENTITY_INFORMATION
    pdu.pduStatus = 0
    pdu.length = ENTITY_STATE_BYTES
    pdu.entityID = EntityID(site, application, entity.number)
    pdu.forceId = entity.force
    k = entity.kind
    pdu.entityType = EntityType(k.kind, k.domain, k.country, k.category)
    pdu.entityAppearance = 0
    pdu.capabilities = 0
    pdu.deadReckoningParameters = DeadReckoningParameters(entity.dead_reckoning)
    pdu.marking = EntityMarking(enums.MARKING_ASCII)
    pdu.marking.setString(entity.name[:enums.MARKING_CHARS])
    return pdu


def check_ids(exercise: int, site: int, application: int) -> None:
    """Raise ValueError unless the exercise (1..255), site and application (1..65534) fit."""
    if not 1 <= exercise <= 255:
        raise ValueError(f"the DIS exercise id must be 1..255, not {exercise}")
    for what, value in (("site", site), ("application", application)):
        if not 1 <= value <= 0xFFFE:
            raise ValueError(f"the DIS {what} number must be 1..65534, not {value}")


class EntityStateBuilder:
    """Serialised Entity State PDUs of a fixed set of entities, one per entity per call."""

    def __init__(self, entities: Sequence[Entity], exercise: int = 1, site: int = 1,
                 application: int = 1) -> None:
        check_ids(exercise, site, application)
        self.entities = list(entities)
        self._pdus = [_template(e, exercise, site, application) for e in self.entities]

    def build(self, time_s: float, position: np.ndarray, velocity: np.ndarray,
              angles: np.ndarray) -> list[bytes]:
        """One PDU per entity: ``position`` (E, 3) ECEF m, ``velocity`` (E, 3) ECEF m/s,
        ``angles`` (E, 3) psi/theta/phi rad, in the entities' order."""
        if not len(position) == len(velocity) == len(angles) == len(self._pdus):
            raise ValueError(f"state for {len(position)} entities, expected {len(self._pdus)}")
        stamp = dis_timestamp(time_s)
        out = []
        for pdu, p, v, a in zip(self._pdus, position.tolist(), velocity.tolist(),
                                angles.tolist(), strict=True):
            pdu.timestamp = stamp
            pdu.entityLocation = Vector3Double(*p)
            pdu.entityLinearVelocity = Vector3Float(*v)
            pdu.entityOrientation = EulerAngles(*a)
            buffer = io.BytesIO()
            pdu.serialize(DataOutputStream(buffer))
            out.append(buffer.getvalue())
        return out
