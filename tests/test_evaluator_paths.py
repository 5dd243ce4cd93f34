"""``acs-evaluator`` refuses an output it could not write before it evaluates anything."""

from __future__ import annotations

from pathlib import Path

import pytest

from apps import evaluator


@pytest.mark.parametrize("flag", ["--out", "--episodes-jsonl"])
def test_an_unwritable_output_is_refused_at_once(flag: str, tmp_path: Path, capsys) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    for path, reason in ((tmp_path, "is a folder"), (blocker / "x.json", "cannot make")):
        assert evaluator.main(["--sim", "s", "--connect", "tcp/127.0.0.1:1", flag,
                               str(path)]) == 2
        assert reason in capsys.readouterr().err


def test_a_missing_folder_is_made_as_the_atomic_write_would(tmp_path: Path) -> None:
    assert evaluator.unwritable(tmp_path / "new" / "eval.json") is None
    assert (tmp_path / "new").is_dir()
