"""One process per agent id: the liveliness token an agent holds while it flies.

An agent process holds the Zenoh liveliness token ``acs/<sim>/agent/<agent>/<session>``
(``<session>`` its Zenoh session id) while it flies as ``<agent>``. :func:`claim_agent`
declares it, then asks for the tokens of that id: if another session holds one, it gives its
own back and raises :class:`DuplicateAgentError`, and the newcomer never sends a command
(two processes answering the same frames as one agent would take the UAVs from each other
tick by tick until both were refused as stale). The first one keeps flying. Two that start
at the same moment may each see the other's token, and then both stop: there was no first.

The server follows the same tokens (:class:`ClaimBook`) and reports a second session behind
one agent id as ``duplicate_agent``, an ``error`` and an event (docs/protocol.md, section 6.7).
A token is a claim, not a credential: on a secured deployment access control decides who may
declare one (docs/security.md).
"""

from __future__ import annotations

import zenoh

from acs_bridge import keys

CLAIM_QUERY_TIMEOUT_S = 1.0
"""How long :func:`claim_agent` waits for the tokens already declared."""


class DuplicateAgentError(RuntimeError):
    """Another process already flies as this agent id."""

    def __init__(self, sim: str, agent: str, others: list[str]) -> None:
        self.agent = agent
        self.others = others
        super().__init__(
            f"another process already flies as agent {agent!r} on acs/{sim} (Zenoh session "
            f"{', '.join(others)}); give this one another name with --agent NAME, or stop "
            "the other one")


def session_id(session: zenoh.Session) -> str:
    """The Zenoh session id, as the last chunk of a claim key."""
    return str(session.info.zid())


class AgentClaim:
    """This process's token for one agent id (:func:`claim_agent` makes one)."""

    def __init__(self, token: zenoh.LivelinessToken, sim: str, agent: str,
                 session: str) -> None:
        self._token = token
        self.sim = sim
        self.agent = agent
        self.session = session
        """This process's Zenoh session id."""

    def close(self) -> None:
        """Give the id back (undeclare the token)."""
        self._token.undeclare()


def claim_agent(session: zenoh.Session, sim: str, agent: str,
                timeout_s: float = CLAIM_QUERY_TIMEOUT_S) -> AgentClaim:
    """Claim ``agent`` on ``sim`` for this session: declare the token, then ask for the
    others; if another session holds one, give this one back and raise
    :class:`DuplicateAgentError` (the server has seen both, and reports it)."""
    keys.check_id(agent, "agent id")
    mine = session_id(session)
    token = session.liveliness().declare_token(keys.agent_claim(sim, agent, mine))
    try:
        others = sorted({keys.claim_of(str(reply.ok.key_expr))[1]
                         for reply in session.liveliness().get(keys.agent_claims(sim, agent),
                                                               timeout=timeout_s)
                         if reply.ok is not None} - {mine})
    except BaseException:
        token.undeclare()
        raise
    if others:
        token.undeclare()
        raise DuplicateAgentError(sim, agent, others)
    return AgentClaim(token, sim, agent, mine)


class ClaimBook:
    """The server's view of the claim tokens: which sessions hold each agent id."""

    def __init__(self) -> None:
        self.holders: dict[str, list[str]] = {}
        """Agent id -> the sessions holding its token, first first."""

    def update(self, key: str, alive: bool) -> list[str] | None:
        """Apply one token change; the holders of that id when a second one just came
        (a duplicate to report), else None."""
        agent, session = keys.claim_of(key)
        holders = self.holders.setdefault(agent, [])
        if not alive:
            if session in holders:
                holders.remove(session)
            if not holders:
                del self.holders[agent]
            return None
        if session in holders:
            return None
        holders.append(session)
        return list(holders) if len(holders) > 1 else None
