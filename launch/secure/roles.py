"""The roles of a secured deployment and the Zenoh access control that enforces them.

The server's router (every other process connects to it) checks each message that crosses
a link against these rules; anything not allowed is dropped (``default_permission: deny``).
A remote is known by its TLS client certificate's common name **and** its user name, both
the identity's name (a subject needs both: a stolen certificate alone, or a password alone,
matches nothing).

- ``server`` (identity ``server``): is the router; publishes frame, monitor and error, answers
  info, reset and latest (its own session is local to the router: no rule applies to it).
- ``agent`` (``agent-<id>``): receives frames, errors and weights; asks info, latest and
  weights; puts on its own ``cmd/<id>`` key only, and holds the claim token of its own id
  (``agent/<id>/<session>``) only.
- ``trainer`` (``trainer``): receives monitor and errors; asks info, latest and history;
  publishes and answers ``weights``.
- ``observer`` (``observer``): receives monitor and errors; asks info, latest and history.
- ``operator`` (``operator``): what an observer may, and asks ``reset`` and the admin space.

Every client role also follows the server's liveliness tokens (``alive/<run>``: presence
and run id).

The keys are those of :mod:`acs_bridge.keys` for every simulation id of the deployment. The
rules name exact keys (the one wildcard, ``acs/<sim>/cmd/*``, is the server's command
subscription, which agents are told of), and Zenoh matches a rule only where it covers the
whole key expression of a message, so a wildcard subscription or query (``acs/**``) matches
no rule and is refused as a whole.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from acs_bridge import keys

ROLES = ("server", "agent", "trainer", "observer", "operator")
"""Every role, in the order their identities are created."""
ADMIN_SPACE = "@/**"
"""Zenoh's admin space (only the operator may query it)."""


@dataclass(frozen=True)
class Identity:
    """One credential set: a certificate common name and a user name, both ``name``."""

    name: str
    """Certificate common name, user name and folder name."""
    role: str
    """One of :data:`ROLES`."""
    agent: str | None = None
    """The agent id (the ``<id>`` of ``cmd/<id>``) for the ``agent`` role."""


def agent_identity(agent: str) -> Identity:
    """The identity of agent ``agent`` (``acs-agent --agent ID``): ``agent-<id>``."""
    return Identity(f"agent-{keys.check_id(agent, 'agent id')}", "agent", agent)


def identities(agents: Iterable[str]) -> list[Identity]:
    """The identities of a deployment whose agents have the ids ``agents``."""
    return [Identity("server", "server"), *(agent_identity(a) for a in sorted(set(agents))),
            Identity("trainer", "trainer"), Identity("observer", "observer"),
            Identity("operator", "operator")]


def _rule(rule_id: str, flow: str, messages: list[str], key_exprs: list[str]) -> dict[str, Any]:
    return {"id": rule_id, "permission": "allow", "flows": [flow], "messages": messages,
            "key_exprs": key_exprs}


def receive(name: str, key_exprs: list[str]) -> list[dict[str, Any]]:
    """Rules letting ``name`` subscribe to ``key_exprs`` and be sent what is published there."""
    return [_rule(f"{name}: subscribe", "ingress", ["declare_subscriber"], key_exprs),
            _rule(f"{name}: be sent", "egress", ["put"], key_exprs)]


def ask(name: str, key_exprs: list[str]) -> list[dict[str, Any]]:
    """Rules letting ``name`` query ``key_exprs`` and be sent the replies."""
    return [_rule(f"{name}: query", "ingress", ["query"], key_exprs),
            _rule(f"{name}: be answered", "egress", ["reply"], key_exprs)]


def publish(name: str, key_exprs: list[str], subscribers: list[str]) -> list[dict[str, Any]]:
    """Rules letting ``name`` put on ``key_exprs`` and learn of the ``subscribers`` (their
    key expressions) its puts go to: a Zenoh client sends a publication only where it knows
    of a matching subscriber, so without that declaration its puts would never leave it."""
    return [_rule(f"{name}: put", "ingress", ["put"], key_exprs),
            _rule(f"{name}: know subscribers", "egress", ["declare_subscriber"], subscribers)]


def answer(name: str, key_exprs: list[str]) -> list[dict[str, Any]]:
    """Rules letting ``name`` declare queryables on ``key_exprs``, get queries, reply."""
    return [_rule(f"{name}: declare queryable", "ingress", ["declare_queryable"], key_exprs),
            _rule(f"{name}: be queried", "egress", ["query"], key_exprs),
            _rule(f"{name}: reply", "ingress", ["reply"], key_exprs)]


def presence(name: str, key_exprs: list[str]) -> list[dict[str, Any]]:
    """Rules letting ``name`` follow the server's liveliness tokens on ``key_exprs`` (its
    presence and run id), also those declared before it joined."""
    return [_rule(f"{name}: follow presence", "ingress",
                  ["declare_liveliness_subscriber", "liveliness_query"], key_exprs),
            _rule(f"{name}: be told of presence", "egress", ["liveliness_token", "reply"],
                  key_exprs)]


def claim(name: str, key_exprs: list[str]) -> list[dict[str, Any]]:
    """Rules letting agent ``name`` hold the liveliness token of its own id on ``key_exprs``
    and see another session's claim to it (:mod:`acs_bridge.agent_claim`)."""
    return [_rule(f"{name}: claim its id", "ingress",
                  ["liveliness_token", "declare_liveliness_subscriber", "liveliness_query"],
                  key_exprs),
            _rule(f"{name}: see rival claims", "egress", ["liveliness_token", "reply"],
                  key_exprs)]


def _per_sim(sims: list[str], *makers: Any) -> list[str]:
    return [make(sim) for sim in sims for make in makers]


def grants(identity: Identity, sims: list[str]) -> list[dict[str, Any]]:
    """The allow rules of one identity over the simulations ``sims`` (none for the server)."""
    name, role = identity.name, identity.role
    stream = _per_sim(sims, keys.frame, keys.error)
    watch = _per_sim(sims, keys.monitor, keys.error)
    queries = _per_sim(sims, keys.info, keys.latest)
    observed = queries + _per_sim(sims, keys.history)   # observers refill gaps from history
    weights = _per_sim(sims, keys.weights)
    alive = presence(name, _per_sim(sims, keys.all_alive))
    if role == "agent":
        own = [keys.command(sim, identity.agent or "") for sim in sims]
        claims = [keys.agent_claims(sim, identity.agent or "") for sim in sims]
        return [*receive(name, stream + weights), *ask(name, queries + weights), *alive,
                *publish(name, own, _per_sim(sims, keys.all_commands)), *claim(name, claims)]
    if role == "trainer":
        return [*receive(name, watch), *ask(name, observed), *alive,
                *publish(name, weights, weights), *answer(name, weights)]
    if role == "observer":
        return [*receive(name, watch), *ask(name, observed), *alive]
    if role == "operator":
        return [*receive(name, watch), *alive,
                *ask(name, [*observed, *_per_sim(sims, keys.reset), ADMIN_SPACE])]
    return []


def access_control(members: list[Identity], sims: list[str]) -> dict[str, Any]:
    """The ``access_control`` section of the server's Zenoh config: default deny, one
    subject and one policy per identity that connects to the server."""
    rules, subjects, policies = [], [], []
    for identity in members:
        granted = grants(identity, sims)
        if not granted:
            continue
        rules += granted
        subjects.append({"id": identity.name, "cert_common_names": [identity.name],
                         "usernames": [identity.name]})
        policies.append({"id": f"{identity.name} ({identity.role})",
                         "subjects": [identity.name], "rules": [r["id"] for r in granted]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}
