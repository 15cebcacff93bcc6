"""``pam-axis compare RUN_DIR RUN_DIR [RUN_DIR ...] [--out DIR]``: several runs of one scenario side by side.

Writes ``compare.png`` (position error, mean-pressure error, valve voltages and - where a run estimated it -
the carriage-mass estimate, overlaid) and ``metrics.md`` (a markdown table of the runs' metrics, also printed)
into
``--out`` (default ``runs/compare-<UTC timestamp>/``), all or nothing. Exit codes: 0 ok, 2 bad input (a
directory that is not a run, runs of different references; one line, nothing written).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pam_axis.scenarios.cli.main import EXIT_OK

COMPARE_FIGURE = "compare.png"
COMPARE_TABLE = "metrics.md"
COMPARE_FILES = (COMPARE_FIGURE, COMPARE_TABLE)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the arguments of ``pam-axis compare``."""
    p.description = __doc__.split("\n\n")[1] if __doc__ else None
    p.add_argument(
        "runs", nargs="+", metavar="RUN_DIR", help="result directories of 'pam-axis run' (two or more)"
    )
    p.add_argument("--out", metavar="DIR", help="output directory (default runs/compare-<timestamp>/)")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Compare the runs; returns the exit code."""
    from pam_axis.atomic import write_file
    from pam_axis.scenarios.outputs.compare import load_runs, metrics_table, plot_compare
    from pam_axis.scenarios.outputs.results import default_out_dir, reserve_out_dir

    runs = load_runs(args.runs)  # CompareError, OutputError: InputErrors, reported by main
    given = args.out if args.out else default_out_dir("compare")
    table = metrics_table(runs)
    with reserve_out_dir(given, files=COMPARE_FILES) as reservation, reservation.directory() as tmp:
        plot_compare(runs, tmp / COMPARE_FIGURE, title=f"{len(runs)} runs of {runs[0].label.split(',')[0]}")
        write_file(tmp / COMPARE_TABLE, table)
    out = Path(given)
    sys.stdout.write(table)
    print(f"wrote {out / COMPARE_FIGURE} and {out / COMPARE_TABLE}")
    return EXIT_OK
