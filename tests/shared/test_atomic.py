"""The one atomic writer: complete at its name or absent, umask honoured, nothing left behind on error."""

from __future__ import annotations

import os
import stat
from collections.abc import Iterator
from pathlib import Path

import pytest

from pam_axis.atomic import PendingFile, atomic_file, reserve, write_file


@pytest.fixture(params=[0o022, 0o077, 0o002])
def mask(request: pytest.FixtureRequest) -> Iterator[int]:
    old = os.umask(request.param)
    try:
        yield request.param
    finally:
        os.umask(old)


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_file_and_directory_get_the_umask_permissions(tmp_path: Path, mask: int) -> None:
    plain = tmp_path / "plain.txt"
    plain.write_text("x")  # what open() gives under this umask
    assert _mode(write_file(tmp_path / "a.txt", "text")) == _mode(plain) == 0o666 & ~mask
    with reserve(tmp_path / "run") as reservation, reservation.directory() as tmp:
        write_file(tmp / "f.csv", b"1,2\n")
    assert _mode(tmp_path / "run") == 0o777 & ~mask
    assert _mode(tmp_path / "run" / "f.csv") == 0o666 & ~mask
    pending = PendingFile(tmp_path / "rec.rrd")
    pending.temp.write_bytes(b"data")
    assert _mode(pending.commit()) == 0o666 & ~mask
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "plain.txt", "rec.rrd", "run"]


def test_a_file_replaces_the_old_one_whole(tmp_path: Path) -> None:
    target = tmp_path / "f.txt"
    write_file(target, "old")
    write_file(target, "new")
    assert target.read_text() == "new"


def test_an_error_leaves_the_old_file_and_no_temporary(tmp_path: Path) -> None:
    target = tmp_path / "f.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError, match="boom"), atomic_file(target) as fh:
        fh.write(b"half")
        raise RuntimeError("boom")
    with pytest.raises(KeyboardInterrupt), atomic_file(tmp_path / "g.txt") as fh:
        raise KeyboardInterrupt
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["f.txt"]


def test_an_error_leaves_no_directory_and_removes_the_parents_it_made(tmp_path: Path) -> None:
    out = tmp_path / "a" / "b" / "run"
    with pytest.raises(ValueError, match="bad"), reserve(out) as reservation, reservation.directory() as tmp:
        write_file(tmp / "x.csv", "1\n")
        raise ValueError("bad")
    assert list(tmp_path.iterdir()) == []


def test_temporary_names_are_unique_and_in_the_target_directory(tmp_path: Path) -> None:
    a, b = PendingFile(tmp_path / "f.rrd"), PendingFile(tmp_path / "f.rrd")
    assert a.temp != b.temp and a.temp.parent == b.temp.parent == tmp_path
    assert a.temp.name.startswith(".f.rrd.")
    a.discard()
    b.discard()
    assert list(tmp_path.iterdir()) == []
