"""The README's benchmark block is exactly what ``benchmarks/readme_table.py`` makes of the committed results.

A figure edited by hand, or results regenerated without regenerating the block, fails here. The results
table of the closed loop is checked against the runs themselves in ``tests/test_closed_loop.py`` (slow).
"""

from __future__ import annotations

from pathlib import Path

from benchmarks import readme_table

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_benchmark_block_is_regenerated_from_the_results() -> None:
    text = README.read_text()
    assert text.count(readme_table.START) == 1 and text.count(readme_table.END) == 1
    block = text.split(readme_table.START, 1)[1].split(readme_table.END, 1)[0]
    assert block == f"\n{readme_table.block()}\n", (
        "README benchmarks are stale: run python -m benchmarks.readme_table"
    )
