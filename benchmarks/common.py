"""Shared helpers of the benchmark scripts: machine description, timing summaries, tables, result files.

Every script prints a plain-text table, writes its numbers as JSON and a markdown snippet (for the README)
under ``benchmarks/results/`` unless told otherwise. Files are written atomically (temporary file + rename),
so an interrupted run never leaves a half-written result.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import importlib.metadata
import json
import math
import os
import platform
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pam_axis.atomic import write_file

#: Default folder for result files: ``benchmarks/results`` next to this module.
RESULTS_DIR = Path(__file__).resolve().parent / "results"

_VERSIONED = ("numpy", "mujoco", "numba", "casadi", "rerun-sdk", "scipy")


def cpu_model() -> str:
    """CPU model name from ``/proc/cpuinfo`` (``platform.processor()`` where that file does not exist)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine_info() -> dict[str, Any]:
    """Describe the machine and software a measurement was taken on.

    Returns
    -------
    dict[str, Any]
        dict with ``nproc`` (CPUs this process may run on), ``cpu_count`` (all logical CPUs), ``cpu_model``,
        ``platform``, ``python``, ``versions`` (installed versions of the numeric stack) and ``utc`` (ISO
        time).
    """
    try:
        nproc = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        nproc = os.cpu_count() or 1
    versions: dict[str, str] = {}
    for dist in _VERSIONED:
        try:
            versions[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            versions[dist] = "not installed"
    return {
        "nproc": nproc,
        "cpu_count": os.cpu_count(),
        "cpu_model": cpu_model(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "versions": versions,
        "utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }


def machine_line(info: dict[str, Any]) -> str:
    """One-line description of :func:`machine_info` for tables and the README."""
    v = info["versions"]
    return (
        f"{info['cpu_model']}, {info['nproc']} CPUs (nproc), Python {info['python']}, mujoco {v['mujoco']}, "
        f"numpy {v['numpy']}, numba {v['numba']}, casadi {v['casadi']}, rerun-sdk {v['rerun-sdk']}; "
        f"measured {info['utc']}"
    )


def time_summary(samples_s: Sequence[float] | np.ndarray) -> dict[str, float]:
    """Median, 99th percentile, maximum, mean and count of a set of durations (seconds).

    Raises
    ------
    ValueError
        No samples, or a sample that is not finite.
    """
    arr = np.asarray(samples_s, dtype=float)
    if arr.size == 0:
        raise ValueError("time_summary needs at least one sample")
    if not np.all(np.isfinite(arr)):
        raise ValueError("time_summary got a non-finite duration")
    return {
        "median_s": float(np.median(arr)),
        "p99_s": float(np.percentile(arr, 99.0)),
        "max_s": float(np.max(arr)),
        "mean_s": float(np.mean(arr)),
        "count": int(arr.size),
    }


def fmt(value: Any, spec: str = ".3g") -> str:
    """Format a table cell: numbers with ``spec``, None and NaN as a dash, anything else by ``str``."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int | float | np.floating | np.integer):
        if isinstance(value, float | np.floating) and not math.isfinite(float(value)):
            return "-"
        return format(value, spec)
    return str(value)


def text_table(headers: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """Format a plain-text table with aligned columns (first column left, the others right-aligned)."""
    cols = len(headers)
    for r in rows:
        if len(r) != cols:
            raise ValueError(f"table row {list(r)!r} has {len(r)} cells, expected {cols}")
    widths = [
        max(len(str(h)), *(len(str(r[i])) for r in rows)) if rows else len(str(h))
        for i, h in enumerate(headers)
    ]

    def line(cells: Sequence[str]) -> str:
        out = [str(cells[0]).ljust(widths[0])]
        out += [str(c).rjust(w) for c, w in zip(cells[1:], widths[1:], strict=True)]
        return "  ".join(out)

    sep = "  ".join("-" * w for w in widths)
    return "\n".join([line(headers), sep, *(line(r) for r in rows)])


def markdown_table(headers: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """Format a GitHub-flavoured markdown table."""
    out = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    for r in rows:
        if len(r) != len(headers):
            raise ValueError(f"table row {list(r)!r} has {len(r)} cells, expected {len(headers)}")
        out.append("| " + " | ".join(str(c) for c in r) + " |")
    return "\n".join(out)


def _atomic_write(path: Path, text: str) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_file(path, text)


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.floating | np.integer):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"cannot write {type(obj).__name__} to JSON")


def write_json(path: Path | str, payload: dict[str, Any]) -> Path:
    """Write ``payload`` as indented JSON (NaN written as null), atomically; returns the path."""

    def clean(obj: Any) -> Any:
        if isinstance(obj, dict):
            return {str(k): clean(v) for k, v in obj.items()}
        if isinstance(obj, list | tuple):
            return [clean(v) for v in obj]
        if isinstance(obj, float | np.floating) and not math.isfinite(float(obj)):
            return None
        return obj

    text = json.dumps(clean(payload), indent=2, default=_json_default, allow_nan=False)
    return _atomic_write(Path(path), text + "\n")


def write_text(path: Path | str, text: str) -> Path:
    """Write a text file (markdown snippet) atomically; returns the path."""
    return _atomic_write(Path(path), text if text.endswith("\n") else text + "\n")


def report(
    args: argparse.Namespace,
    info: dict[str, Any],
    headers: Sequence[str],
    rows: Sequence[Sequence[str]],
    note: str,
    results: Any,
) -> None:
    """Print a script's table, note and machine line; write its results as JSON and the same as markdown.

    Parameters
    ----------
    args
        The parsed command line, with ``json_out`` and ``md_out`` (:func:`add_output_args`).
    info
        The machine description (:func:`machine_info`).
    headers, rows
        The table, as text cells.
    note
        What the table means (targets, load); may be empty.
    results
        The numbers, written as ``{"machine": info, "results": results}``.
    """
    print(text_table(headers, rows))
    if note:
        print(note)
    print(machine_line(info))
    write_json(args.json_out, {"machine": info, "results": results})
    body = markdown_table(headers, rows) + (f"\n\n{note}" if note else "")
    write_text(args.md_out, f"{body}\n\n{machine_line(info)}\n")


def add_comparison_args(parser: argparse.ArgumentParser, against_help: str) -> None:
    """Add ``--label``, ``--before FILE.json``, ``--against PYTHON`` and ``--against-label``.

    They name this code in the table, show an earlier result of the script beside it, and measure another
    checkout (by the Python of its environment) interleaved with this one; ``against_help`` says how.
    """
    parser.add_argument("--label", default="this checkout", help="name of this code in the table")
    parser.add_argument(
        "--before", type=Path, metavar="FILE.json", help="an earlier result of this script to show beside"
    )
    parser.add_argument("--against", metavar="PYTHON", help=against_help)
    parser.add_argument("--against-label", default="other checkout", help="name of that code in the table")


def add_output_args(parser: argparse.ArgumentParser, stem: str) -> None:
    """Add ``--json-out`` and ``--md-out`` with defaults ``benchmarks/results/<stem>.json`` / ``.md``."""
    parser.add_argument(
        "--json-out",
        type=Path,
        default=RESULTS_DIR / f"{stem}.json",
        help=f"where to write the numbers as JSON (default: benchmarks/results/{stem}.json)",
    )
    parser.add_argument(
        "--md-out",
        type=Path,
        default=RESULTS_DIR / f"{stem}.md",
        help=f"where to write the markdown table for the README (default: benchmarks/results/{stem}.md)",
    )
