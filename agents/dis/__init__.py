"""DIS output: the battle as IEEE 1278.1 Entity State PDUs (``acs-dis``, docs/dis.md).

The ``acs-dis`` process (:mod:`apps.dis`) follows the lossy ``monitor`` frame stream
as an observer and sends, every tick, one Entity State PDU per UAV, radar and target of one
world over UDP. It imports ``acs_bridge`` only, never the engine.

Modules, one job each:

- ``enums``: every DIS enumeration value we send (force, entity kinds, dead reckoning...).
- ``entities``: who is who: the stable entity id, name, force and type of each entity.
- ``kinematics``: ECEF velocity and DIS Euler angles from a frame's ENU velocity and LLA.
- ``pdu``: Entity State PDUs built and serialised with the ``opendis`` package.
- ``udp``: the UDP sender, with clear errors.
"""
