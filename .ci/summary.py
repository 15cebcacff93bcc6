"""Sum the pytest runs of a CI run: one line per environment, then ``total: N passed, N failed, N skipped``.

Reads pytest's JUnit XML reports (one per environment, named after it); standard library only.
"""

from __future__ import annotations

import sys
import xml.etree.ElementTree as ET
from pathlib import Path


def counts(report: Path) -> dict[str, int]:
    """Count passed, failed (failures and errors) and skipped (skips and xfails) tests of one report."""
    root = ET.parse(report).getroot()
    suites = [root] if root.tag == "testsuite" else list(root.iter("testsuite"))
    tests = sum(int(s.get("tests", 0)) for s in suites)
    failed = sum(int(s.get("failures", 0)) + int(s.get("errors", 0)) for s in suites)
    skipped = sum(int(s.get("skipped", 0)) for s in suites)
    return {"passed": tests - failed - skipped, "failed": failed, "skipped": skipped}


def line(c: dict[str, int]) -> str:
    """Format the counts as one line."""
    return f"{c['passed']} passed, {c['failed']} failed, {c['skipped']} skipped"


def main(paths: list[str]) -> int:
    """Print the counts of every report and their total; return the exit code."""
    total = {"passed": 0, "failed": 0, "skipped": 0}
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
