"""The README is short and points to every page; the benchmark block of docs/results.md is regenerated.

The benchmark block must be exactly what ``benchmarks/readme_table.py`` makes of the committed results: a
figure edited by hand, or results regenerated without regenerating the block, fails here. The results table
of the closed loop is checked against the runs themselves in ``tests/scenarios/test_closed_loop.py`` (slow).
"""

from __future__ import annotations

import re
from pathlib import Path

from benchmarks import readme_table

REPO = Path(__file__).resolve().parents[2]
README = REPO / "README.md"
DOCS = REPO / "docs"
#: The two quick-start commands, exactly: CI and tests/scenarios/test_output_paths.py run them as written.
QUICK_START = (
    "python3 -m venv .venv && .venv/bin/pip install -e . && .venv/bin/pam-axis run nominal "
    "--out runs/nominal --save runs/nominal.rrd --overwrite",
    'python3 -m venv .venv && .venv/bin/pip install -e ".[test]" && .venv/bin/python -m pytest',
)


def _pages() -> set[str]:
    """Every Markdown page of docs/ but the site's front page, as a path relative to the repository."""
    pages = {f"docs/{p.relative_to(DOCS).as_posix()}" for p in DOCS.rglob("*.md") if "_build" not in p.parts}
    return pages - {"docs/index.md"}


def test_benchmark_block_is_regenerated_from_the_results() -> None:
    assert readme_table.README == DOCS / "results.md"
    text = readme_table.README.read_text()
    assert text.count(readme_table.START) == 1 and text.count(readme_table.END) == 1
    block = text.split(readme_table.START, 1)[1].split(readme_table.END, 1)[0]
    assert block == f"\n{readme_table.block()}\n", (
        "docs/results.md benchmarks are stale: run python -m benchmarks.readme_table"
    )


def test_readme_is_short_and_keeps_the_quick_start_commands() -> None:
    text = README.read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 150
    lines = text.splitlines()
    for command in QUICK_START:
        assert command in lines, command
    # the layout comes right after the quick start
    headings = [line for line in lines if line.startswith("## ")]
    assert headings[:2] == ["## Quick start", "## Layout"]


def test_readme_links_every_docs_page_and_every_link_resolves() -> None:
    text = README.read_text(encoding="utf-8")
    targets = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text)
    for target in targets:
        assert (REPO / target).exists(), f"README links to {target}, which does not exist"
    linked = {t for t in targets if t.startswith("docs/") and t.endswith(".md")}
    assert linked == _pages(), f"pages not in the README's index: {sorted(_pages() - linked)}"


def test_readme_layout_names_every_package_folder() -> None:
    """Every folder of the repository holding an ``__init__.py`` at its top has a row in the layout table."""
    text = README.read_text(encoding="utf-8")
    layout = text.split("## Layout", 1)[1].split("\n## ", 1)[0]
    rows = {m.group(1) for m in re.finditer(r"^\| `([^`]+)/` \|", layout, re.M)}
    packages = {p.parent.name for p in REPO.glob("*/__init__.py")}
    assert packages <= rows, f"package folders missing from the README layout: {sorted(packages - rows)}"
