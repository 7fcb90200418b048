"""atomic.py: files written whole; several in one background thread after a ``before`` step."""
from __future__ import annotations

from pathlib import Path

import pytest

from scara_cosim import atomic


def test_background_files_appear_whole_only_after_before_ran(tmp_path: Path):
    a, b = tmp_path / "a.txt", tmp_path / "b.json"
    old = tmp_path / "old.csv"
    old.write_text("older run\n")
    seen = []

    def before():
        seen.append((a.exists(), b.exists()))     # neither is in place yet
        old.unlink()

    job = atomic.write_texts_background([(a, "alpha\n"), (b, "{}\n")], before=before)
    job.wait()
    assert seen == [(False, False)]
    assert a.read_text() == "alpha\n" and b.read_text() == "{}\n" and not old.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.json"]     # no temporary file left


def test_background_failure_in_before_leaves_no_file_and_is_raised_by_wait(tmp_path: Path):
    a, b = tmp_path / "a.txt", tmp_path / "b.txt"

    def before():
        raise PermissionError("cannot remove the older run's files")

    job = atomic.write_texts_background([(a, "alpha\n"), (b, "beta\n")], before=before)
    with pytest.raises(PermissionError, match="older run"):
        job.wait()
    job.wait(quiet=True)                      # quiet: joined, not raised again
    assert list(tmp_path.iterdir()) == []


def test_background_failure_on_the_second_file_keeps_the_first_and_cleans_up(tmp_path: Path):
    a = tmp_path / "a.txt"
    b = tmp_path / "sub" / "b.txt"
    (tmp_path / "sub").mkdir()
    # a folder in b's place (made in the thread, before the renames): the rename onto b fails
    job = atomic.write_texts_background([(a, "alpha\n"), (b, "beta\n")], before=b.mkdir)
    with pytest.raises(OSError):
        job.wait()
    assert a.read_text() == "alpha\n"
    assert [p.name for p in (tmp_path / "sub").iterdir()] == ["b.txt"] and b.is_dir()   # its temporary file is gone
