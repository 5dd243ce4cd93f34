"""Which agent may command which UAV: a fixed assignment the server enforces.

``acs-server --assign alpha=uav_0,uav_1 --assign bravo=uav_2`` reserves UAVs for agents: a
command from any other agent that names a reserved UAV is refused with ``not_assigned``. UAVs
nobody is assigned stay open to every agent, under the one-owner lease
(:mod:`acs_bridge.ownership`). Agents are known by the ``<agent>`` chunk of their command key
``cmd/<agent>``; in a secured deployment access control lets only that agent's identity put on
that key, so identity, key and UAVs are bound together (docs/security.md). The assignment is
announced in ``info.assignment``, and :class:`~acs_bridge.client.Client` sends for its own UAVs
only.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from acs_bridge import keys


def parse_assignment(text: str) -> tuple[str, tuple[str, ...]]:
    """``AGENT=UAV[,UAV...]`` as (agent, UAVs); ValueError with the reason otherwise."""
    agent, sep, uavs = text.partition("=")
    names = tuple(u.strip() for u in uavs.split(",") if u.strip())
    if not sep or not agent.strip() or not names:
        raise ValueError(f"an assignment is AGENT=UAV[,UAV...], not {text!r}")
    return keys.check_id(agent.strip(), "agent id"), names


def merge_assignments(pairs: Sequence[tuple[str, tuple[str, ...]]]
                      ) -> dict[str, tuple[str, ...]]:
    """``--assign`` values as agent -> UAVs (an agent named twice gets both lists)."""
    out: dict[str, tuple[str, ...]] = {}
    for agent, uavs in pairs:
        out[agent] = out.get(agent, ()) + uavs
    return out


def check_assignment(assignment: Mapping[str, Sequence[str]], uavs: Sequence[str]
                     ) -> dict[str, tuple[str, ...]]:
    """``assignment`` checked against the engine's UAV ids ``uavs`` (ValueError: a UAV that
    does not exist, or one assigned twice), as agent -> UAVs."""
    out: dict[str, tuple[str, ...]] = {}
    holder: dict[str, str] = {}
    for agent, names in assignment.items():
        keys.check_id(agent, "agent id")
        for uav in names:
            if uav not in uavs:
                raise ValueError(f"assignment {agent}={','.join(names)}: no UAV {uav!r} "
                                 f"(the engine's UAVs: {', '.join(uavs)})")
            if uav in holder and holder[uav] != agent:
                raise ValueError(f"UAV {uav!r} is assigned to {holder[uav]!r} and {agent!r}")
            holder[uav] = agent
        out[agent] = tuple(dict.fromkeys(names))
    return out


def not_assigned(assignment: Mapping[str, Sequence[str]], agent: str, uavs: Sequence[str]
                 ) -> tuple[str, ...]:
    """The UAVs of ``uavs`` that ``assignment`` reserves for an agent other than ``agent``."""
    if not assignment:
        return ()
    mine = set(assignment.get(agent, ()))
    reserved = {u for names in assignment.values() for u in names}
    return tuple(u for u in uavs if u in reserved and u not in mine)


def commandable(assignment: Mapping[str, Sequence[str]], agent: str, uavs: Sequence[str]
                ) -> tuple[str, ...]:
    """The UAVs of ``uavs`` that ``agent`` may command: its own and the unreserved ones."""
    return tuple(u for u in uavs if not not_assigned(assignment, agent, (u,)))


def check_commands_some(assignment: Mapping[str, Sequence[str]], agent: str,
                        uavs: Sequence[str]) -> tuple[str, ...]:
    """The UAVs ``agent`` may command; ValueError, naming who holds them and how to fly as
    one of them, when the assignment leaves it none."""
    mine = commandable(assignment, agent, uavs)
    if not mine:
        holders = "; ".join(f"{a}: {', '.join(names)}" for a, names in assignment.items())
        raise ValueError(f"agent {agent!r} may command no UAV: the server reserves every UAV "
                         f"for other agents ({holders}); fly as one of them with --agent NAME")
    return mine


def own_columns(assignment: Mapping[str, Sequence[str]], agent: str, uavs: Sequence[str],
                velocity: np.ndarray, direction: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """Of a command for every UAV (``uavs``, the engine's column order), the columns and ids
    of the UAVs ``agent`` may command: its own and the unreserved ones (all, if it has none
    reserved and nobody else has either)."""
    free = commandable(assignment, agent, uavs)
    if len(free) == len(uavs):
        return velocity, direction, tuple(uavs)
    columns = [uavs.index(u) for u in free]
    return velocity[:, columns], direction[:, columns], free
