"""The changelog of docs/protocol.md (section 11) names every documented name that is new
since version 1, or gone since.

The names are read from the document's own structure (:func:`study.protocol_names.
documented_names`: message kinds and fields, ``info`` keys, event kinds and fields, key
expressions, queryables, selector parameters, error codes); those of the last version-1
document were read by the same function into ``docs/protocol-v1-names.json``.
"""

from __future__ import annotations

import re

from study import protocol_names


def changed_names() -> dict[str, set[str]]:
    """By kind, the names the document and the version-1 document do not share."""
    now = protocol_names.documented_names(protocol_names.DOC.read_text())
    then = protocol_names.v1_names()
    assert set(now) == set(then)
    return {kind: set(now[kind]) ^ set(then[kind]) for kind in now}


def named(log: str, name: str) -> bool:
    """Whether ``log`` names ``name`` in backticks, alone or as a field path (`info.limits`)."""
    return re.search(rf"`(?:\w+\.)*{re.escape(name)}`", log) is not None


def test_every_name_changed_since_version_1_is_in_the_changelog() -> None:
    log = protocol_names.changelog(protocol_names.DOC.read_text())
    missing = {kind: sorted(n for n in names if not named(log, n))
               for kind, names in changed_names().items()}
    assert not any(missing.values()), f"section 11's changelog does not name {missing}"


def test_the_extraction_finds_what_version_2_added() -> None:
    changed = changed_names()
    assert {"run", "seq", "limits", "history"} <= changed["message_fields"]
    assert {"count", "kinds"} <= changed["event_fields"]
    assert changed["selector_parameters"] == {"from", "to"}
    assert "acs/<sim>/history" in changed["queryables"]
    assert {"too_large", "owner_conflict", "not_assigned"} <= changed["error_codes"]


def test_a_name_is_named_only_in_backticks() -> None:
    assert named("`info.limits` and `seq`", "limits") and named("`seq`", "seq")
    assert not named("the limits, `frame.sequence`", "limits")
    assert not named("`sequence`", "seq") and not named("`seq.x`", "seq")
