"""The CI summary (.ci/summary.py) counts every outcome of a real pytest JUnit report under its own name."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]

OUTCOME_TESTS = """
import pytest


def test_passes():
    pass


def test_fails():
    assert False


@pytest.fixture
def broken():
    raise RuntimeError("setup")


def test_errors(broken):
    pass


def test_skips():
    pytest.skip("not here")


@pytest.mark.xfail(reason="known", strict=True)
def test_xfails():
    assert False


@pytest.mark.xfail(reason="known", strict=True)
def test_xpasses_strictly():
    pass
"""


def test_summary_counts_xfails_apart_from_skips(tmp_path):
    """Each outcome lands in its own count: fail, error and strict xpass as failed, xfail apart from skip."""
    (tmp_path / "test_outcomes.py").write_text(OUTCOME_TESTS, encoding="utf-8")
    reports = []
    for name in ("newest", "lowest"):
        report = tmp_path / f"{name}.xml"
        args = ["-q", "-p", "no:cacheprovider", f"--junitxml={report}", "test_outcomes.py"]
        subprocess.run(
            [sys.executable, "-m", "pytest", *args], cwd=tmp_path, capture_output=True, check=False
        )
        reports.append(str(report))
    out = subprocess.run(
        [sys.executable, str(REPO / ".ci" / "summary.py"), *reports, str(tmp_path / "missing.xml")],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.splitlines()
    assert out == [
        "  newest   1 passed, 3 failed, 1 skipped, 1 xfailed",
        "  lowest   1 passed, 3 failed, 1 skipped, 1 xfailed",
        "total: 2 passed, 6 failed, 2 skipped, 2 xfailed",
    ]
