"""Zenoh key expressions of the protocol, all under ``acs/<sim>/``.

| key                         | who                 | what                                        |
|-----------------------------|---------------------|---------------------------------------------|
| ``acs/<sim>/info``          | server queryable    | the ``info`` message                        |
| ``acs/<sim>/reset``         | server queryable    | ``reset`` request in, frame 0 (or error) out |
| ``acs/<sim>/latest``        | server queryable    | the latest frame                            |
| ``acs/<sim>/frame``         | server publishes    | every frame, congestion control BLOCK       |
| ``acs/<sim>/monitor``       | server publishes    | the same frames, DROP (for viewers)         |
| ``acs/<sim>/cmd/<agent>``   | agents publish      | ``command`` messages, BLOCK                 |
| ``acs/<sim>/error``         | server publishes    | ``error`` messages for refused input        |
| ``acs/<sim>/weights``       | trainer publishes   | ``weights`` messages (actors), BLOCK; its   |
|                             | trainer queryable   | queryable answers the latest one            |
| ``acs/<sim>/history``       | server queryable    | ``history`` of recent frames, by ``seq``    |
| ``acs/<sim>/alive/<run>``   | server liveliness   | token held while run ``<run>`` is served    |
| ``acs/<sim>/agent/<agent>/<session>`` | agent liveliness | token held while Zenoh session       |
|                             |                     | ``<session>`` flies as ``<agent>``          |
"""

from __future__ import annotations

import re

PREFIX = "acs"
"""First chunk of every key."""

_SIM_ID = re.compile(r"^[A-Za-z0-9_\-]+$")


def check_id(name: str, what: str = "simulation id") -> str:
    """Return ``name`` if it is a valid single key chunk (letters, digits, ``_``, ``-``)."""
    if not _SIM_ID.match(name):
        raise ValueError(f"{what} {name!r} may only hold letters, digits, '_' and '-'")
    return name


def info(sim: str) -> str:
    """Key of the ``info`` queryable."""
    return f"{PREFIX}/{sim}/info"


def reset(sim: str) -> str:
    """Key of the ``reset`` queryable."""
    return f"{PREFIX}/{sim}/reset"


def latest(sim: str) -> str:
    """Key of the latest-frame queryable."""
    return f"{PREFIX}/{sim}/latest"


def frame(sim: str) -> str:
    """Key frames are published on (lossless)."""
    return f"{PREFIX}/{sim}/frame"


def monitor(sim: str) -> str:
    """Key frames are also published on for viewers that may drop (lossy)."""
    return f"{PREFIX}/{sim}/monitor"


def command(sim: str, agent: str) -> str:
    """Key agent ``agent`` publishes its commands on."""
    return f"{PREFIX}/{sim}/cmd/{agent}"


def all_commands(sim: str) -> str:
    """Key expression matching every agent's commands."""
    return f"{PREFIX}/{sim}/cmd/*"


def error(sim: str) -> str:
    """Key refusals are published on."""
    return f"{PREFIX}/{sim}/error"


def weights(sim: str) -> str:
    """Key a trainer publishes actor weights on (and answers queries for the latest)."""
    return f"{PREFIX}/{sim}/weights"


def history(sim: str) -> str:
    """Key of the queryable answering recent frames (selector parameters ``from``, ``to``)."""
    return f"{PREFIX}/{sim}/history"


def alive(sim: str, run: str) -> str:
    """Liveliness token a server holds while it serves run ``run`` of ``sim``."""
    return f"{PREFIX}/{sim}/alive/{run}"


def all_alive(sim: str) -> str:
    """Key expression matching every run's liveliness token of ``sim``."""
    return f"{PREFIX}/{sim}/alive/*"


def run_of_alive(key: str) -> str:
    """The ``<run>`` chunk of a liveliness token key ``acs/<sim>/alive/<run>``."""
    return key.rsplit("/", 1)[-1]


def agent_claim(sim: str, agent: str, session: str) -> str:
    """Liveliness token Zenoh session ``session`` holds while it flies as ``agent``."""
    return f"{PREFIX}/{sim}/agent/{agent}/{session}"


def agent_claims(sim: str, agent: str = "*") -> str:
    """Key expression matching the claim tokens of ``agent`` (every agent's with ``*``)."""
    return f"{PREFIX}/{sim}/agent/{agent}/*"


def claim_of(key: str) -> tuple[str, str]:
    """The ``(agent, session)`` chunks of a claim token key."""
    agent, session = key.rsplit("/", 2)[-2:]
    return agent, session
