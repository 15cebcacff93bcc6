"""Fixtures shared by the command-line tests on hostile input."""

from __future__ import annotations

from pathlib import Path

import pytest

from pam_axis.twin.plant import Twin


@pytest.fixture
def workdir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Give an empty working directory inside an empty parent, and no simulation allowed."""
    root = tmp_path / "root"
    work = root / "work"
    work.mkdir(parents=True)
    monkeypatch.chdir(work)

    def no_step(self, *args, **kwargs):
        raise AssertionError("a refused input must not start a simulation")

    monkeypatch.setattr(Twin, "step", no_step)
    return work
