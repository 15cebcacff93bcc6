"""Sum the pytest runs of a CI run: one line per environment, then the total.

Each line reads ``N passed, N failed, N skipped, N xfailed``. Reads pytest's JUnit XML reports (one per
environment, named after it); standard library only. JUnit XML has no expected-failure outcome: pytest
writes an xfail as a ``<skipped type="pytest.xfail">`` element, which is counted here as xfailed, not
as skipped.
"""

from __future__ import annotations

import sys
import xml.etree.ElementTree as ET
from pathlib import Path

OUTCOMES = ("passed", "failed", "skipped", "xfailed")


def counts(report: Path) -> dict[str, int]:
    """Count passed, failed (failures and errors), skipped and xfailed tests of one report."""
    root = ET.parse(report).getroot()
    c = dict.fromkeys(OUTCOMES, 0)
    for case in root.iter("testcase"):
        if case.find("failure") is not None or case.find("error") is not None:
            c["failed"] += 1
        elif (skip := case.find("skipped")) is not None:
            c["xfailed" if skip.get("type") == "pytest.xfail" else "skipped"] += 1
        else:
            c["passed"] += 1
    return c


def line(c: dict[str, int]) -> str:
    """Format the counts as one line."""
    return ", ".join(f"{c[k]} {k}" for k in OUTCOMES)


def main(paths: list[str]) -> int:
    """Print the counts of every report and their total; return the exit code."""
    total = dict.fromkeys(OUTCOMES, 0)
    for path in map(Path, paths):
        if not path.is_file():
            continue
        c = counts(path)
        print(f"  {path.stem:<8} {line(c)}")
        total = {k: total[k] + c[k] for k in total}
    print(f"total: {line(total)}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
