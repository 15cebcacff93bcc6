"""Bit-identity of the closed loop: sha256 digests of every series column of the built-in scenarios.

Runs the built-in scenarios ``nominal``, ``mass_change``, ``payload_step``, ``sensor_faults``, ``valve_stuck``
and ``identification`` in this process (:func:`pam_axis.scenarios.closed_loop.runner.run_scenario`), each
twice: with the paper method, and with ``method = "rti"`` plus ``mass_estimation = true`` (the overrides
``pam-axis run --method rti --mass-estimation`` applies). Every column of the series is digested (sha256 of
its dtype, shape and raw bytes) except ``nmpc_time_s``, which is wall-clock time.

A refactor that must not change any result writes the digests before it and checks them after::

    python -m benchmarks.series_identity --write benchmarks/results/series_identity.json
    python -m benchmarks.series_identity --check benchmarks/results/series_identity.json

``--check`` exits 1 and names every scenario / method / column whose digest differs (or is missing).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.common import machine_info, machine_line, text_table, write_json
from pam_axis.scenarios.closed_loop.runner import run_scenario
from pam_axis.scenarios.schema.scenario import load_builtin

#: The built-in scenarios that are run.
SCENARIOS = ("nominal", "mass_change", "payload_step", "sensor_faults", "valve_stuck", "identification")
#: Label of each variant -> the scenario overrides it applies (``Scenario.with_overrides``).
VARIANTS: dict[str, dict[str, Any]] = {
    "paper": {"method": "paper"},
    "rti+mass_estimation": {"method": "rti", "mass_estimation": True},
}
#: Series columns that depend on the wall clock, not on the computation.
SKIPPED_COLUMNS = ("nmpc_time_s",)
#: --quick: simulated time, s, of each run.
QUICK_DURATION_S = 0.2


def column_digest(values: np.ndarray) -> str:
    """Return the sha256 hex digest of one series column: its dtype, its shape and its raw bytes."""
    arr = np.ascontiguousarray(values)
    h = hashlib.sha256()
    h.update(f"{arr.dtype.str}{arr.shape}".encode())
    h.update(arr.tobytes())
    return h.hexdigest()


def series_digests(series: dict[str, np.ndarray]) -> dict[str, str]:
    """Return the digest of every column of ``series`` except :data:`SKIPPED_COLUMNS`, by column name."""
    return {name: column_digest(series[name]) for name in sorted(series) if name not in SKIPPED_COLUMNS}


def run_all(
    scenarios: Sequence[str], duration_s: float | None = None, out: Any = sys.stdout
) -> dict[str, dict[str, dict[str, Any]]]:
    """Run every scenario with every variant; returns ``{scenario: {variant: {rows, diverged, columns}}}``."""
    results: dict[str, dict[str, dict[str, Any]]] = {}
    for name in scenarios:
        results[name] = {}
        for label, overrides in VARIANTS.items():
            scenario = load_builtin(name).with_overrides(duration_s=duration_s, **overrides)
            t0 = time.perf_counter()
            result = run_scenario(scenario)
            digests = series_digests(result.series)
            results[name][label] = {
                "rows": len(result.series["t_s"]),
                "diverged": result.diverged,
                "columns": digests,
            }
            print(f"  {name:15s} {label:20s} {time.perf_counter() - t0:6.1f} s", file=out, flush=True)
    return results


def differences(reference: dict[str, Any], current: dict[str, Any]) -> list[str]:
    """Return one line per scenario / variant / column (or row count, divergence) that differs."""
    lines = []
    for name in sorted(set(reference) | set(current)):
        ref_runs, cur_runs = reference.get(name, {}), current.get(name, {})
        for label in sorted(set(ref_runs) | set(cur_runs)):
            ref, cur = ref_runs.get(label), cur_runs.get(label)
            if ref is None or cur is None:
                lines.append(f"{name} / {label}: {'not in the reference' if ref is None else 'not run'}")
                continue
            for key in ("rows", "diverged"):
                if ref[key] != cur[key]:
                    lines.append(f"{name} / {label} / {key}: {ref[key]} in the reference, now {cur[key]}")
            ref_cols, cur_cols = ref["columns"], cur["columns"]
            for col in sorted(set(ref_cols) | set(cur_cols)):
                if col not in cur_cols:
                    lines.append(f"{name} / {label} / {col}: column missing")
                elif col not in ref_cols:
                    lines.append(f"{name} / {label} / {col}: column not in the reference")
                elif ref_cols[col] != cur_cols[col]:
                    lines.append(f"{name} / {label} / {col}: digest differs")
    return lines


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """Command line of the script."""
    p = argparse.ArgumentParser(
        prog="python -m benchmarks.series_identity", description=__doc__.split("\n\n")[0]
    )
    mode = p.add_mutually_exclusive_group(required=True)
    mode.add_argument("--write", type=Path, metavar="FILE", help="write the digests to FILE (JSON)")
    mode.add_argument("--check", type=Path, metavar="FILE", help="compare the digests with FILE")
    p.add_argument(
        "--scenario",
        action="append",
        choices=SCENARIOS,
        help="run only this scenario (repeatable; default all of them)",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help=f"shorten every run to {QUICK_DURATION_S} s (to check the script; a reference written with "
        "--quick is only comparable with another --quick run)",
    )
    return p.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the scenarios, then write or check the digests; returns the exit code."""
    args = parse_args(argv)
    scenarios = tuple(args.scenario) if args.scenario else SCENARIOS
    duration = QUICK_DURATION_S if args.quick else None
    reference = None
    if args.check is not None:
        reference = json.loads(args.check.read_text(encoding="utf-8"))
        if bool(reference.get("quick")) != args.quick:
            written = "with" if reference.get("quick") else "without"
            print(f"error: {args.check} was written {written} --quick", file=sys.stderr)
            return 2
    print(f"Task: {len(scenarios)} scenarios x {len(VARIANTS)} variants", flush=True)
    results = run_all(scenarios, duration)
    info = machine_info()
    rows = [
        [name, label, str(run["rows"]), "yes" if run["diverged"] else "no", str(len(run["columns"]))]
        for name, runs in results.items()
        for label, run in runs.items()
    ]
    print(text_table(["scenario", "variant", "rows", "diverged", "columns digested"], rows))
    print(machine_line(info))
    if args.write is not None:
        write_json(args.write, {"machine": info, "quick": args.quick, "results": results})
        print(f"Wrote {args.write}")
        return 0
    assert reference is not None
    wanted = {name: runs for name, runs in reference["results"].items() if name in scenarios}
    diffs = differences(wanted, results)
    if diffs:
        print(f"NOT bit-identical to {args.check}:")
        for line in diffs:
            print(f"  {line}")
        return 1
    n = sum(len(run["columns"]) for runs in results.values() for run in runs.values())
    print(f"bit-identical to {args.check}: {n} columns of {len(rows)} runs")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
