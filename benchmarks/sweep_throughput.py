"""Sweep throughput: samples per minute on 1 and 2 local workers and on a 2-worker Dask LocalCluster.

Run from the repository root::

    python -m benchmarks.sweep_throughput          # 16 Monte Carlo samples of the built-in spec, full length
    python -m benchmarks.sweep_throughput --quick  # 4 samples of 0.5 s, each case once (keeps it working)

The same samples (``scenarios/builtin/sweeps/monte_carlo.toml``, shortened to ``--samples``) run through
``pam_axis.scenarios.sweeps.run.run_sweep`` in the order local x1, local x2, dask x2, local x2, local x1, so
that slow drift of the shared machine's load hits both worker counts alike; each case's figure is the median
of its runs. Wall time includes starting the pool (and the Dask LocalCluster). The speed-up is local x2 over
local x1.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.common import (
    add_output_args,
    fmt,
    machine_info,
    report,
)
from pam_axis.scenarios.sweeps.run import build_tasks, run_sweep
from pam_axis.scenarios.sweeps.spec import load_spec

SPEC = Path(__file__).resolve().parent.parent / "scenarios" / "builtin" / "sweeps" / "monte_carlo.toml"
ORDER = (("local", 1), ("local", 2), ("dask", 2), ("local", 2), ("local", 1))
#: ``--quick``: each case once (the repeats only steady the medians of a measurement).
QUICK_ORDER = tuple(dict.fromkeys(ORDER))


def measure(samples: int, duration_s: float | None, order: tuple[tuple[str, int], ...] = ORDER) -> dict:
    """Measure the samples per minute of every case in ``order``, and their medians per case."""
    spec = dataclasses.replace(load_spec(SPEC), mc_samples=samples)
    if duration_s is not None:
        spec = dataclasses.replace(spec, duration_s=duration_s)
    tasks = build_tasks(spec)
    runs: list[dict] = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, (engine, workers) in enumerate(order):
            start = time.perf_counter()
            result = run_sweep(
                spec,
                Path(tmp) / f"{i}",
                tasks=tasks,
                engine=engine,
                workers=workers,
                progress=False,
                summary=False,
            )
            wall = time.perf_counter() - start
            failed = sum(1 for row in result.rows if row.get("error"))
            runs.append(
                {
                    "engine": engine,
                    "workers": workers,
                    "samples": len(result.rows),
                    "failed_samples": failed,
                    "wall_time_s": wall,
                    "samples_per_min": 60.0 * len(result.rows) / wall,
                    "load_average_1min": os.getloadavg()[0],
                }
            )
    cases = {}
    for engine, workers in dict.fromkeys(order):
        rates = [r["samples_per_min"] for r in runs if (r["engine"], r["workers"]) == (engine, workers)]
        cases[f"{engine}_x{workers}"] = float(np.median(rates))
    return {
        "runs": runs,
        "median_samples_per_min": cases,
        "speedup_local_2_over_1": cases["local_x2"] / cases["local_x1"],
        "samples": samples,
        "duration_s": duration_s,
    }


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark, print the table, write JSON and markdown."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--quick", action="store_true", help="tiny configuration: 4 samples of 0.5 s, each case once"
    )
    parser.add_argument("--samples", type=int, default=16, help="Monte Carlo samples per case (default 16)")
    add_output_args(parser, "sweep_throughput")
    args = parser.parse_args(argv)
    if args.samples < 1:
        parser.error("--samples must be >= 1")
    samples, duration = (4, 0.5) if args.quick else (args.samples, None)
    res = measure(samples, duration, QUICK_ORDER if args.quick else ORDER)
    info = machine_info()
    headers = ["engine", "workers", "samples/min (median)"]
    rows = [
        [key.split("_x")[0], key.split("_x")[1], fmt(rate, ".1f")]
        for key, rate in res["median_samples_per_min"].items()
    ]
    note = f"Speed-up of 2 local workers over 1: {res['speedup_local_2_over_1']:.2f}."
    report(args, info, headers, rows, note, res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
