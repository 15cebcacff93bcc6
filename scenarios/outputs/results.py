"""Result files of a run, written atomically.

A run directory holds ``metrics.json``, ``timeseries.csv``, ``scenario.toml`` (the scenario as resolved, so
the run can be repeated exactly) and ``figure.png``. Everything is written into a hidden temporary directory
next to the target, which is renamed into place only once every file is complete: an interrupted run (Ctrl-C,
a crash) leaves either the complete directory or nothing.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pam_axis.atomic import OutputError, Reservation, reserve, write_file
from pam_axis.errors import InputError
from pam_axis.tables import table_bytes

METRICS_FILE = "metrics.json"
TIMESERIES_FILE = "timeseries.csv"
#: The same series as Parquet (float64 columns), for tools that read large logs column-wise.
TIMESERIES_PARQUET_FILE = "timeseries.parquet"
SCENARIO_FILE = "scenario.toml"
FIGURE_FILE = "figure.png"
RUN_FILES = (METRICS_FILE, TIMESERIES_FILE, TIMESERIES_PARQUET_FILE, SCENARIO_FILE, FIGURE_FILE)

__all__ = ["OutputError", "reserve_out_dir", "write_run"]


def default_out_dir(name: str, root: str | Path = "runs", now: _dt.datetime | None = None) -> Path:
    """``runs/<name>-<UTC timestamp>/``, with a numeric suffix if that already exists."""
    now = now or _dt.datetime.now(_dt.UTC)
    base = Path(root) / f"{name}-{now.strftime('%Y%m%d-%H%M%S')}"
    candidate, n = base, 2
    while candidate.exists():
        candidate = base.with_name(f"{base.name}-{n}")
        n += 1
    return candidate


def reserve_out_dir(
    path: str | Path, *, overwrite: bool = False, files: Sequence[str] = RUN_FILES
) -> Reservation:
    """Check before a run that ``path`` can become its result directory, and lock it until released.

    Absent or an empty directory, or with ``overwrite`` a previous result (a directory holding only
    ``files``); see :func:`pam_axis.atomic.check_output` for everything that is checked. The one way a
    command gets its output directory: ``with reserve_out_dir(...) as r, r.directory() as tmp:``.
    """
    return reserve(path, flag="--out", existing="replace" if overwrite else "refuse", replaceable=files)


def _plain_number(x: Any) -> Any:
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def metrics_to_json(metrics: Mapping[str, Any]) -> str:
    """Format the metrics as JSON (numpy scalars as numbers, non-finite values as null)."""

    def convert(v: Any) -> Any:
        if isinstance(v, Mapping):
            return {str(k): convert(x) for k, x in v.items()}
        if isinstance(v, list | tuple | np.ndarray):
            return [convert(x) for x in v]
        return _plain_number(v)

    return json.dumps(convert(metrics), indent=2, allow_nan=False) + "\n"


def timeseries_to_csv(series: Mapping[str, np.ndarray]) -> str:
    """Format the series as CSV text, one row per sample, every value with full (round-trip) precision."""
    columns = list(series)
    arrays = [np.asarray(series[c], dtype=float) for c in columns]
    n = len(arrays[0]) if arrays else 0
    if any(len(a) != n for a in arrays):
        raise InputError("timeseries columns differ in length")
    lines = [",".join(columns)]
    rows = np.column_stack(arrays).tolist() if n else []
    lines.extend(",".join(map(repr, row)) for row in rows)
    return "\n".join(lines) + "\n"


def read_timeseries_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Read a ``timeseries.csv`` back into a dict of float arrays."""
    with open(path, encoding="utf-8") as fh:
        header = fh.readline().strip().split(",")
        data = np.loadtxt(fh, delimiter=",", ndmin=2)
    if data.size == 0:
        return {c: np.empty(0) for c in header}
    return {c: data[:, i].copy() for i, c in enumerate(header)}


def default_figure(
    series: Mapping[str, np.ndarray],
    path: Path,
    title: str | None = None,
    events: Sequence[tuple[float, str]] = (),
) -> None:
    """Write ``figure.png`` as :func:`~pam_axis.scenarios.outputs.figure.plot_run` draws it, events marked."""
    from pam_axis.scenarios.outputs.figure import plot_run

    plot_run(series, path, title=title, events=events)


def write_run(
    out_dir: str | Path | Reservation,
    *,
    series: Mapping[str, np.ndarray],
    metrics: Mapping[str, Any],
    scenario_toml: str,
    figure: Callable[[Mapping[str, np.ndarray], Path], None] | None = default_figure,
) -> Path:
    """Write the run's files into ``out_dir``, all or nothing.

    Parameters
    ----------
    out_dir : str | Path | pam_axis.atomic.Reservation
        The result directory (absent or an empty directory, see :func:`reserve_out_dir`), or a reservation of
        it (:func:`reserve_out_dir`; with ``overwrite`` it replaces a previous result).
    series : Mapping[str, numpy.ndarray]
        The run's time series (the columns of ``timeseries.csv``).
    metrics : Mapping[str, Any]
        What goes into ``metrics.json``.
    scenario_toml : str
        The resolved scenario as TOML text.
    figure : Callable[[Mapping[str, numpy.ndarray], Path], None] | None, optional
        ``figure(series, path)`` draws ``figure.png`` (not drawn for fewer than 2 samples); None: none.

    Returns
    -------
    Path
        The result directory (as given).
    """
    with contextlib.ExitStack() as stack:
        if isinstance(out_dir, Reservation):
            reservation = out_dir
        else:
            reservation = stack.enter_context(reserve_out_dir(out_dir))
        tmp = stack.enter_context(reservation.directory())
        write_file(tmp / TIMESERIES_FILE, timeseries_to_csv(series))
        write_file(tmp / TIMESERIES_PARQUET_FILE, table_bytes(series, ".parquet"))
        write_file(tmp / SCENARIO_FILE, scenario_toml)
        if figure is not None and len(next(iter(series.values()), ())) >= 2:
            figure(series, tmp / FIGURE_FILE)
        write_file(tmp / METRICS_FILE, metrics_to_json(metrics))
    return reservation.given
