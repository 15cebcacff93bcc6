"""Fixtures shared by the command-line tests."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture
def workdir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Give an empty working directory inside an empty parent, made the current directory.

    A test that must see nothing written anywhere checks the parent (``workdir.parent``); a test that gives a
    command inputs writes them there, so that the working directory itself starts empty.
    """
    root = tmp_path / "root"
    work = root / "work"
    work.mkdir(parents=True)
    monkeypatch.chdir(work)
    return work
