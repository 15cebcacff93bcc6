"""Several runs side by side: an overlaid figure and a markdown table of their metrics.

A run directory is what ``pam-axis run`` writes (``metrics.json``, ``timeseries.csv``, ``scenario.toml``).
:func:`load_runs` checks every directory before anything is drawn: the files exist and parse, the series have
the columns the figure needs, and all runs share one reference (same sample grid and z_ref) - otherwise the
overlay would compare different tasks. Runs are labelled by scenario name and controller settings (method,
mass estimate, observer) and the plant's carriage mass.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pam_axis.errors import InputError
from pam_axis.scenarios.outputs.results import (
    METRICS_FILE,
    SCENARIO_FILE,
    TIMESERIES_FILE,
    read_timeseries_csv,
)
from pam_axis.toml_files import TomlFileError, load_toml

#: Series columns the comparison reads (the mass estimate is optional: older runs lack it).
COMPARE_COLUMNS = ("t_s", "z_m", "z_ref_m", "p_mean_pa", "p_mean_ref_pa", "valve_left_v", "valve_right_v")
MASS_COLUMN = "carriage_mass_hat_kg"
#: Metrics shown in the table: (key, header, scale, format).
TABLE_METRICS = (
    ("max_position_error_moving_m", "max moving mm", 1e3, ".3f"),
    ("max_position_error_steady_m", "max steady mm", 1e3, ".3f"),
    ("rms_position_error_m", "rms mm", 1e3, ".3f"),
    ("max_mean_pressure_error_moving_bar", "p_M moving bar", 1.0, ".3f"),
    ("max_mean_pressure_error_steady_bar", "p_M steady bar", 1.0, ".3f"),
    ("nmpc_step_time_median_s", "step median us", 1e6, ".0f"),
    ("nmpc_step_time_p99_s", "step p99 us", 1e6, ".0f"),
)


class CompareError(InputError):
    """A run directory that cannot be compared (missing or bad files, a different reference)."""


@dataclass(frozen=True)
class Run:
    """One loaded run: its directory, label, series, metrics and whether it estimated the mass."""

    path: Path
    label: str
    series: dict[str, np.ndarray]
    metrics: dict[str, Any]
    mass_estimation: bool


def _label(scenario: dict[str, Any]) -> tuple[str, bool]:
    c = scenario.get("controller", {})
    p = scenario.get("plant", {})
    method = str(c.get("method", "paper"))
    mass_est = bool(c.get("mass_estimation", False))
    parts = [str(scenario.get("name", "?")), method + (" + mass est." if mass_est else "")]
    if c.get("observer", True) is False:
        parts.append("no observer")
    if "carriage_mass_kg" in p:
        parts.append(f"{float(p['carriage_mass_kg']):g} kg")
    return ", ".join(parts), mass_est


def load_run(path: str | Path) -> Run:
    """Load and check one run directory; :class:`CompareError` with a one-line reason."""
    d = Path(path)
    if not d.is_dir():
        raise CompareError(f"{d}: not a directory")
    for name in (METRICS_FILE, TIMESERIES_FILE, SCENARIO_FILE):
        if not (d / name).is_file():
            raise CompareError(f"{d}: no {name} (not a run directory of 'pam-axis run')")
    try:
        metrics = json.loads((d / METRICS_FILE).read_text(encoding="utf-8"))
        scenario = load_toml(d / SCENARIO_FILE, "scenario file")
        series = read_timeseries_csv(d / TIMESERIES_FILE)
    except TomlFileError as exc:
        raise CompareError(str(exc)) from None
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise CompareError(
            f"{d}: unreadable run files: {str(exc).splitlines()[0] if str(exc) else exc!r}"
        ) from None
    if not isinstance(metrics, dict):
        raise CompareError(f"{d}: {METRICS_FILE} is not a JSON object")
    missing = [c for c in COMPARE_COLUMNS if c not in series]
    if missing:
        raise CompareError(f"{d}: {TIMESERIES_FILE} lacks the columns {', '.join(missing)}")
    if series["t_s"].size < 2:
        raise CompareError(f"{d}: {TIMESERIES_FILE} has fewer than 2 samples")
    label, mass_est = _label(scenario)
    return Run(d, label, series, metrics, mass_est and MASS_COLUMN in series)


def load_runs(paths: Sequence[str | Path]) -> list[Run]:
    """Load at least two run directories that share one reference."""
    if len(paths) < 2:
        raise CompareError("compare needs at least two run directories")
    seen: set[Path] = set()
    for p in paths:
        rp = Path(p).resolve()
        if rp in seen:
            raise CompareError(f"{p}: given twice")
        seen.add(rp)
    runs = [load_run(p) for p in paths]
    first = runs[0]
    t0, z0 = first.series["t_s"], first.series["z_ref_m"]
    for r in runs[1:]:
        t, z = r.series["t_s"], r.series["z_ref_m"]
        if t.shape != t0.shape or not np.allclose(t, t0, rtol=0.0, atol=1e-9):
            raise CompareError(
                f"{r.path}: its sample times differ from {first.path} ({t.size} vs {t0.size} samples): "
                "compare runs of one scenario"
            )
        if not np.allclose(z, z0, rtol=0.0, atol=1e-9):
            raise CompareError(
                f"{r.path}: its reference z_ref differs from {first.path}: compare runs of one scenario"
            )
    labels = [r.label for r in runs]
    if len(set(labels)) < len(labels):  # same settings twice: add the directory name
        runs = [
            Run(r.path, f"{r.label} [{r.path.name}]", r.series, r.metrics, r.mass_estimation) for r in runs
        ]
    return runs


def metrics_table(runs: Sequence[Run]) -> str:
    """Return the runs' metrics as a GitHub-flavoured markdown table."""
    headers = ["run", *(h for _, h, _, _ in TABLE_METRICS), "diverged"]
    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    for r in runs:
        cells = [r.label]
        for key, _, scale, spec in TABLE_METRICS:
            v = r.metrics.get(key)
            cells.append(format(v * scale, spec) if isinstance(v, int | float) and math.isfinite(v) else "-")
        cells.append("yes" if r.metrics.get("diverged") else "no")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot_compare(runs: Sequence[Run], path: str | Path, title: str | None = None) -> Path:
    """Overlay the runs in one figure, written atomically.

    Position error (mm), mean-pressure error (bar), valve voltages (V) and, where a run estimated it, the
    carriage-mass estimate (kg).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from pam_axis.scenarios.outputs.figure import plot_figure_atomic
    from pam_axis.twin.params import BAR

    with_mass = any(r.mass_estimation for r in runs)
    rows = 4 + int(with_mass)
    fig = Figure(figsize=(11.0, 2.3 * rows + 0.6), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, 1, sharex=True)
    colours = [f"C{i % 10}" for i in range(len(runs))]
    for r, col in zip(runs, colours, strict=True):
        s = r.series
        t = s["t_s"]
        axes[0].plot(t, 1e3 * (s["z_m"] - s["z_ref_m"]), color=col, lw=0.9, label=r.label)
        axes[1].plot(t, (s["p_mean_pa"] - s["p_mean_ref_pa"]) / BAR, color=col, lw=0.9)
        axes[2].plot(t, s["valve_left_v"], color=col, lw=0.8)
        axes[3].plot(t, s["valve_right_v"], color=col, lw=0.8)
        if with_mass and r.mass_estimation:
            axes[4].plot(t, s[MASS_COLUMN], color=col, lw=1.1)
    axes[0].set_ylabel("z - z_ref [mm]")
    axes[1].set_ylabel("p_M - p_M,ref [bar]")
    axes[2].set_ylabel("valve left [V]")
    axes[3].set_ylabel("valve right [V]")
    if with_mass:
        axes[4].set_ylabel("m_C estimate [kg]")
    axes[-1].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(True, lw=0.4, alpha=0.6)
    axes[0].legend(loc="upper right", fontsize=8)
    fig.suptitle(title or "comparison of runs")
    return plot_figure_atomic(fig, path)
