"""The summary of a sweep: pass rates against the paper's bars, worst cases, a figure.

The bars (:mod:`pam_axis.scenarios.outputs.bars`; paper section 6; ``docs/parameters.md`` section 11), checked
per sample:

- max position error while the reference moves <= 2 mm, or <= 6 mm when the carriage mass at the start of the
  run is >= 43 kg (the paper's 18 + 25 kg case: the same controller with the added mass);
- max position error at rest (reference at rest for >= 0.5 s) <= 0.3 mm;
- max mean-pressure error while moving <= 1.1 bar, at rest <= 0.1 bar.

A sample that diverged or raised fails every bar. A metric that a finished run could not measure (e.g. a run
too short to have a steady phase) is "n/a" for that bar: it counts neither way. A sample passes when it
fails no bar.
"""

from __future__ import annotations

import io
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pam_axis.atomic import write_file
from pam_axis.scenarios.outputs.bars import (
    HEAVY_MASS_KG,
    MOVING_BAR_HEAVY_M,
    MOVING_BAR_M,
    PRESSURE_MOVING_BAR_BAR,
    PRESSURE_STEADY_BAR_BAR,
    STEADY_BAR_M,
    moving_bar_m,
)
from pam_axis.scenarios.sweeps.spec import SweepSpec

SUMMARY_FILE = "summary.md"
FIGURE_FILE = "summary.png"


@dataclass(frozen=True)
class Bar:
    """One bar: a metric column, its limit for a row, and how it is shown."""

    title: str
    column: str
    limit: Callable[[Mapping[str, Any]], float]
    definition: str


BARS = (
    Bar(
        "position error, moving",
        "max_position_error_moving_m",
        lambda row: moving_bar_m(row["carriage_mass_kg"]),
        f"<= {MOVING_BAR_M * 1e3:g} mm (m_C < {HEAVY_MASS_KG:g} kg), <= {MOVING_BAR_HEAVY_M * 1e3:g} mm "
        f"(m_C >= {HEAVY_MASS_KG:g} kg)",
    ),
    Bar("position error, steady", "max_position_error_steady_m",
        lambda row: STEADY_BAR_M, f"<= {STEADY_BAR_M * 1e3:g} mm"),
    Bar("mean-pressure error, moving", "max_mean_pressure_error_moving_bar",
        lambda row: PRESSURE_MOVING_BAR_BAR, f"<= {PRESSURE_MOVING_BAR_BAR:g} bar"),
    Bar("mean-pressure error, steady", "max_mean_pressure_error_steady_bar",
        lambda row: PRESSURE_STEADY_BAR_BAR, f"<= {PRESSURE_STEADY_BAR_BAR:g} bar"),
)  # fmt: skip


def failed(row: Mapping[str, Any]) -> bool:
    """Tell whether the run diverged or raised."""
    return bool(row.get("diverged")) or bool(row.get("error"))


def check_bar(row: Mapping[str, Any], bar: Bar) -> bool | None:
    """Check one bar: True / False, None if the finished run did not measure it."""
    if failed(row):
        return False
    value = row.get(bar.column)
    if value is None or not math.isfinite(value):
        return None
    return value <= bar.limit(row)


def passed(row: Mapping[str, Any]) -> bool:
    """Tell whether the sample fails no bar (and measured at least one)."""
    results = [check_bar(row, bar) for bar in BARS]
    return False not in results and any(r is True for r in results)


def pass_rates(rows: Sequence[Mapping[str, Any]]) -> dict[str, tuple[int, int]]:
    """Per bar title (and ``"all"``): (passed, counted) samples."""
    out = {}
    for bar in BARS:
        results = [check_bar(r, bar) for r in rows]
        out[bar.title] = (sum(r is True for r in results), sum(r is not None for r in results))
    out["all"] = (sum(passed(r) for r in rows), len(rows))
    return out


def _mm(x: Any) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x * 1e3:.2f}"


def _bar(x: Any) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.3f}"


def _value(x: Any) -> str:
    return f"{x:.4g}" if isinstance(x, float) else str(x)


def _status(row: Mapping[str, Any]) -> str:
    if row.get("error"):
        text = str(row["error"]).replace("|", "/").replace("\n", " ")
        return ("diverged: " if row.get("diverged") else "error: ") + text[:120]
    return "pass" if passed(row) else "fail"


def _rate(n: int, d: int) -> str:
    return f"{n} / {d} ({100.0 * n / d:.1f} %)" if d else "n/a"


def render_summary(spec: SweepSpec, rows: Sequence[Mapping[str, Any]], worst: int = 5) -> str:
    """Render the summary as Markdown text."""
    params = [*spec.columns, *(["carriage_mass_kg"] if "carriage_mass_kg" not in spec.columns else [])]
    n_failed = sum(failed(r) for r in rows)
    lines = [f"# Sweep `{spec.name}`", ""]
    if spec.description:
        lines += [spec.description, ""]
    duration = f", duration {spec.duration_s:g} s" if spec.duration_s is not None else ""
    lines += [
        f"Base scenario `{spec.scenario}`{duration}; {len(rows)} samples, "
        f"{n_failed} failed (diverged or error).",
        "",
        "## Pass rates",
        "",
        "| bar | limit | passed / measured |",
        "|---|---|---|",
    ]
    rates = pass_rates(rows)
    for bar in BARS:
        lines.append(f"| {bar.title} | {bar.definition} | {_rate(*rates[bar.title])} |")
    lines += [
        f"| **all bars** | every bar met, run finished | **{_rate(*rates['all'])}** |",
        "",
        "Failed runs (diverged or error) fail every bar; a metric a finished run did not measure (n/a) "
        "counts neither way.",
        "",
    ]
    header = "| sample | " + " | ".join(params) + " | max moving [mm] | steady [mm] | p_M moving [bar] | " \
        "p_M steady [bar] | result |"  # fmt: skip
    rule = "|" + "---|" * (len(params) + 6)

    def table_row(r: Mapping[str, Any]) -> str:
        cells = [str(r["sample"]), *(_value(r.get(p)) for p in params)]
        cells += [_mm(r.get("max_position_error_moving_m")), _mm(r.get("max_position_error_steady_m")),
                  _bar(r.get("max_mean_pressure_error_moving_bar")),
                  _bar(r.get("max_mean_pressure_error_steady_bar")), _status(r)]  # fmt: skip
        return "| " + " | ".join(cells) + " |"

    def severity(r: Mapping[str, Any]) -> tuple[int, float]:
        value = r.get("max_position_error_moving_m")
        finite = value is not None and math.isfinite(value)
        ratio = value / moving_bar_m(r["carriage_mass_kg"]) if finite else math.inf
        return (1 if failed(r) else 0, ratio)

    lines += [f"## Worst {min(worst, len(rows))} cases", "", "By failure, then by max moving position error "
              "relative to its bar.", "", header, rule]  # fmt: skip
    lines += [table_row(r) for r in sorted(rows, key=severity, reverse=True)[:worst]]
    if "carriage_mass_kg" not in spec.grid:  # a mass grid has its own table below
        lines += mass_bands(rows)
    if spec.grid and not spec.mc_samples:
        lines += ["", f"## By {', '.join(spec.grid)}", "", header, rule]
        lines += [table_row(r) for r in rows]
    lines += ["", f"![errors]({FIGURE_FILE})", ""]
    return "\n".join(lines)


def mass_bands(rows: Sequence[Mapping[str, Any]], width_kg: float = 5.0) -> list[str]:
    """Render pass rate and worst moving error per carriage-mass band as Markdown lines.

    Only when the carriage mass takes more than five values.
    """
    masses = sorted({r["carriage_mass_kg"] for r in rows})
    if len(masses) <= 5:
        return []
    header = "| carriage mass [kg] | samples | passed | worst max moving [mm] |"
    lines = ["", "## By carriage mass", "", header, "|---|---|---|---|"]
    lo = math.floor(masses[0] / width_kg) * width_kg
    while lo <= masses[-1]:
        band = [r for r in rows if lo <= r["carriage_mass_kg"] < lo + width_kg]
        if band:
            worst = [r["max_position_error_moving_m"] for r in band if not failed(r)]
            lines.append(f"| {lo:g} .. {lo + width_kg:g} | {len(band)} | {sum(passed(r) for r in band)} | "
                         f"{_mm(max(worst)) if worst else 'n/a'} |")  # fmt: skip
        lo += width_kg
    return lines


def render_figure(rows: Sequence[Mapping[str, Any]], path: Path) -> None:
    """Max moving error vs carriage mass, and the distributions of the moving and steady errors (PNG)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    ok = [r for r in rows if not failed(r)]
    bad = [r for r in rows if failed(r)]
    mass = [r["carriage_mass_kg"] for r in ok]
    moving = [1e3 * r["max_position_error_moving_m"] for r in ok]
    steady = [
        1e3 * r["max_position_error_steady_m"] for r in ok if math.isfinite(r["max_position_error_steady_m"])
    ]
    fig = Figure(figsize=(13, 4), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 3)
    ax = axes[0]
    ax.plot(mass, moving, "o", ms=4, label="finished runs")
    if bad:
        top = max([*moving, MOVING_BAR_HEAVY_M * 1e3]) * 1.1
        ax.plot([r["carriage_mass_kg"] for r in bad], [top] * len(bad), "rx", label="diverged / error")
    all_mass = [r["carriage_mass_kg"] for r in rows]
    lo, hi = min(all_mass) - 1.0, max(all_mass) + 1.0
    ax.hlines(MOVING_BAR_M * 1e3, lo, min(hi, HEAVY_MASS_KG), colors="k", linestyles="--", lw=1, label="bar")
    if hi >= HEAVY_MASS_KG:
        ax.hlines(MOVING_BAR_HEAVY_M * 1e3, HEAVY_MASS_KG, hi, colors="k", linestyles="--", lw=1)
    ax.set(xlabel="carriage mass [kg]", ylabel="max position error, moving [mm]", title="error vs mass")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    axes[1].hist(moving, bins=min(20, max(len(moving), 1)), color="C0")
    axes[1].axvline(MOVING_BAR_M * 1e3, color="k", ls="--", lw=1)
    axes[1].set(xlabel="max position error, moving [mm]", ylabel="samples", title="moving error distribution")
    axes[2].hist(steady, bins=min(20, max(len(steady), 1)), color="C1")
    axes[2].axvline(STEADY_BAR_M * 1e3, color="k", ls="--", lw=1)
    axes[2].set(xlabel="max position error, steady [mm]", ylabel="samples", title="steady error distribution")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    write_file(path, buf.getvalue())


def write_summary(out_dir: Path | str, spec: SweepSpec, rows: Sequence[Mapping[str, Any]]) -> Path:
    """Write ``summary.md`` and ``summary.png`` into ``out_dir``; returns the Markdown file."""
    out_dir = Path(out_dir)
    render_figure(rows, out_dir / FIGURE_FILE)
    path = out_dir / SUMMARY_FILE
    write_file(path, render_summary(spec, rows).encode())
    return path
