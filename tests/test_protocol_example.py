"""The worked example of docs/protocol.md (section 10) is what real servers send, byte for byte.

The section is regenerated from a fresh capture (:mod:`study.protocol_example`) and compared
with the document as it is; any byte, byte count or number that differs fails the test, with
the diff.
"""

from __future__ import annotations

import pytest

from study import protocol_example
from study.protocol_capture import capture

pytestmark = pytest.mark.e2e  # every test here starts real processes


@pytest.fixture(scope="module")
def generated() -> str:
    """docs/protocol.md as :mod:`study.protocol_example` would write it now."""
    document = protocol_example.DOC.read_text()
    return protocol_example.with_section(document, protocol_example.render(capture()))


def test_the_worked_example_is_what_the_servers_send(generated: str) -> None:
    diff = protocol_example.differences(protocol_example.DOC.read_text(), generated)
    assert not diff, f"section 10 is stale: run python -m study.protocol_example\n{diff}"


def test_one_changed_digit_is_a_difference(generated: str) -> None:
    head, begin, section = generated.partition(protocol_example.BEGIN)
    at = next(i for i, c in enumerate(section) if c.isdigit())
    changed = section[:at] + str((int(section[at]) + 1) % 10) + section[at + 1:]
    assert protocol_example.differences(head + begin + changed, generated)
