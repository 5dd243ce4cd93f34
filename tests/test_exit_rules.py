"""The rules behind the exit codes, without processes: how a child's end is told, when an
evaluation is complete, and that a dead reader does not kill the writer."""

from __future__ import annotations

import os

import pytest

from agents.evaluation.completeness import exit_status, mark_completeness, stop_reason
from launch.output import say
from launch.watch import ChildExit, describe_exit


@pytest.mark.parametrize(("code", "text"), [(0, "exited with status 0"),
                                            (2, "exited with status 2"),
                                            (-9, "was killed by SIGKILL"),
                                            (-15, "was killed by SIGTERM")])
def test_an_exit_is_told_in_words(code: int, text: str) -> None:
    assert describe_exit(code) == text
    assert str(ChildExit("trainer", code)) == f"the trainer {text}"


@pytest.mark.parametrize(("episodes", "requested", "signalled", "complete", "status"), [
    (10, 10, False, True, 0),     # the episodes it was asked for
    (12, 10, False, True, 0),     # K worlds may finish together
    (3, 10, False, False, 1),     # the frames stopped
    (3, 10, True, False, 0),      # the user stopped it
    (0, 10, True, False, 1),      # nothing to report, whatever stopped it
    (0, None, False, False, 1),
    (4, None, False, True, 0),    # no target: whatever came
])
def test_completeness_and_exit_status(episodes: int, requested: int | None, signalled: bool,
                                      complete: bool, status: int) -> None:
    report = {"episodes": episodes}
    mark_completeness(report, requested, stop_reason(episodes, requested, signalled), 60.0)
    assert report["complete"] is complete and exit_status(report) == status
    assert ("incomplete_reason" in report) is not complete


def test_say_survives_a_reader_that_is_gone() -> None:
    read_end, write_end = os.pipe()
    os.close(read_end)
    with os.fdopen(write_end, "w") as stream:
        assert say("lost", stream) is False   # EPIPE: silenced, not raised
        assert say("also lost", stream) is True   # now written to /dev/null
