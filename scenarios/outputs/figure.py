"""The run figure, after the paper's Fig. 6/7: desired trajectories on top, tracking errors below.

Four panels on one time axis in s: carriage position z_ref and z in m; mean pressure p_M,ref and p_M in bar
(absolute); position error z - z_ref in mm; mean-pressure error p_M - p_M,ref in bar. Drawn with matplotlib's
object API on the Agg canvas (no display, no global pyplot state), on a fixed layout (:data:`PANELS`), and
written atomically.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from pam_axis.atomic import atomic_file
from pam_axis.errors import InputError
from pam_axis.scenarios.outputs import columns
from pam_axis.twin.params import BAR

#: Series columns the figure reads (a subset of the closed loop's series contract).
FIGURE_COLUMNS = columns.FIGURE
#: Output formats by file suffix.
FORMATS = {".png": "png", ".pdf": "pdf", ".svg": "svg"}

_DESIRED = dict(color="0.55", lw=2.2, label="desired")
_ACTUAL = dict(color="tab:blue", lw=1.1, label="actual")
_ERROR = dict(color="tab:red", lw=1.0)

#: The panels' rectangles (left, bottom, width, height) in figure fractions, top to bottom, and where the
#: legend and the title sit: the layout matplotlib's constrained layout finds for this figure, fixed, so that
#: drawing it does not measure every tick label three times (two thirds of the figure's drawing time).
PANELS = (
    (0.0900, 0.6669, 0.9048, 0.2670),
    (0.0900, 0.4724, 0.9048, 0.1780),
    (0.0900, 0.2539, 0.9048, 0.1780),
    (0.0900, 0.0594, 0.9048, 0.1780),
)
_LEGEND_ANCHOR = (0.995, 0.998)
_TITLE_Y = 0.995


def _columns(series: Mapping[str, Any]) -> dict[str, np.ndarray]:
    missing = [c for c in FIGURE_COLUMNS if c not in series]
    if missing:
        raise InputError(f"series lacks the columns {missing}")
    cols = {c: np.asarray(series[c], dtype=float) for c in FIGURE_COLUMNS}
    shapes = {v.shape for v in cols.values()}
    if len(shapes) != 1 or len(next(iter(shapes))) != 1:
        raise InputError(f"series columns must be 1-D and of one length, got shapes {sorted(shapes)}")
    if cols["t_s"].size < 2:
        raise InputError(f"series has {cols['t_s'].size} samples; a figure needs at least 2")
    return cols


def _target(path: str | os.PathLike[str]) -> tuple[Path, str]:
    target = Path(path)
    fmt = FORMATS.get(target.suffix.lower())
    if fmt is None:
        raise InputError(f"figure path {str(target)!r} must end in one of {sorted(FORMATS)}")
    if target.is_dir():
        raise InputError(f"figure path {str(target)!r} is a directory")
    if not target.parent.is_dir():
        raise FileNotFoundError(
            f"figure path {str(target)!r}: directory {str(target.parent)!r} does not exist"
        )
    return target, fmt


def build_figure(
    series: Mapping[str, Any], title: str | None = None, events: Sequence[tuple[float, str]] = ()
) -> Figure:
    """Draw the run figure as a matplotlib :class:`~matplotlib.figure.Figure` (not written).

    Parameters
    ----------
    series
        Columns of the closed-loop series contract (SI); at least :data:`FIGURE_COLUMNS`.
    title
        Figure title (e.g. the scenario name and carriage mass).
    events
        Scenario events ``(t_s, text)`` (e.g. a payload step), marked by a dotted line on every panel.
    """
    c = _columns(series)
    t = c["t_s"]
    fig = Figure(figsize=(8.0, 8.0), dpi=120)
    FigureCanvasAgg(fig)
    axes = fig.subplots(4, 1, sharex=True)
    for ax, rect in zip(axes, PANELS, strict=True):
        ax.set_position(rect)
    ax_z, ax_p, ax_ez, ax_ep = axes
    ax_z.plot(t, c["z_ref_m"], **_DESIRED)
    ax_z.plot(t, c["z_m"], **_ACTUAL)
    ax_z.set_ylabel(r"$z$ [m]")
    ax_p.plot(t, c["p_mean_ref_pa"] / BAR, **_DESIRED)
    ax_p.plot(t, c["p_mean_pa"] / BAR, **_ACTUAL)
    ax_p.set_ylabel(r"$p_M$ [bar abs]")
    e_z = 1e3 * (c["z_m"] - c["z_ref_m"])
    ax_ez.plot(t, e_z, **_ERROR)
    ax_ez.set_ylabel(r"$e_z$ [mm]")
    e_p = (c["p_mean_pa"] - c["p_mean_ref_pa"]) / BAR
    ax_ep.plot(t, e_p, **_ERROR)
    ax_ep.set_ylabel(r"$e_{p_M}$ [bar]")
    ax_ep.set_xlabel(r"$t$ [s]")
    ax_ep.set_xlim(t[0], t[-1])
    for ax, err, unit in ((ax_ez, e_z, "mm"), (ax_ep, e_p, "bar")):
        ax.axhline(0.0, color="0.3", lw=0.6)
        finite = err[np.isfinite(err)]
        if finite.size:
            ax.text(
                0.995,
                0.95,
                f"max |e| = {np.max(np.abs(finite)):.3g} {unit}",
                transform=ax.transAxes,
                ha="right",
                va="top",
                fontsize="small",
                bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="0.7", alpha=0.85),
            )
    for ax in axes:
        ax.grid(True, lw=0.4, alpha=0.6)
        for t_event, _ in events:
            ax.axvline(float(t_event), color="tab:purple", lw=0.9, ls=":")
    for t_event, text in events:
        ax_z.annotate(
            str(text),
            xy=(float(t_event), 1.0),
            xycoords=("data", "axes fraction"),
            xytext=(2, -2),
            textcoords="offset points",
            ha="left",
            va="top",
            fontsize="x-small",
            color="tab:purple",
            bbox=dict(boxstyle="square,pad=0.1", fc="white", ec="none", alpha=0.8),
        )
    ax_z.set_title("Desired and actual trajectories", fontsize="medium", loc="left")
    ax_ez.set_title("Tracking errors, actual - desired", fontsize="medium", loc="left")
    handles, labels = ax_z.get_legend_handles_labels()
    fig.legend(
        handles,
        labels,
        loc="upper right",
        bbox_to_anchor=_LEGEND_ANCHOR,
        ncols=2,
        fontsize="small",
        frameon=False,
    )
    if title:
        fig.suptitle(title, y=_TITLE_Y)
    return fig


def plot_run(
    series: Mapping[str, Any],
    path: str | os.PathLike[str],
    title: str | None = None,
    events: Sequence[tuple[float, str]] = (),
) -> Path:
    """Draw the run figure and write it atomically (temporary file in the same directory, then rename).

    Parameters
    ----------
    series
        Columns of the closed-loop series contract (SI); at least :data:`FIGURE_COLUMNS`.
    path
        Output file; the suffix picks the format (``.png``, ``.pdf`` or ``.svg``).
    title
        Figure title.
    events
        Scenario events ``(t_s, text)`` to mark (``RunResult.events``).

    Returns
    -------
    pathlib.Path
        The file written.

    Raises
    ------
    ValueError
        Missing or inconsistent columns, too few samples, an unknown suffix or a directory as path.
    FileNotFoundError
        The directory of ``path`` does not exist.
    """
    return plot_figure_atomic(build_figure(series, title, events), path)


def plot_figure_atomic(fig: Figure, path: str | os.PathLike[str]) -> Path:
    """Write a figure atomically (temporary file in the same directory, then rename).

    The suffix of ``path`` picks the format.
    """
    target, fmt = _target(path)
    with atomic_file(target) as fh:
        fig.savefig(fh, format=fmt)
    return target
