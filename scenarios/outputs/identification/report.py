"""``report.md``: what was fitted, how well, and what the data cannot tell apart.

Sections: the data and method; a table of parameter, start value, identified value, standard error and unit;
the residuals (rms, max); the correlation matrix of the fitted values; warnings in plain words; and the
assumption behind the standard errors.
"""

from __future__ import annotations

import math

import numpy as np

from pam_axis.twin.identification.result import FitResult
from pam_axis.twin.param_files import identified_source

STANDARD_ERROR_NOTE = (
    "Standard errors are s^2 (J^T J)^-1 with s^2 the residual variance: they hold for independent residuals "
    "of equal spread. Systematic model error (hysteresis, a load cell's offset) makes them optimistic."
)


def _num(x: float) -> str:
    if not math.isfinite(x):
        return "not determined"
    return f"{x:.6g}"


def format_report(result: FitResult, date: str) -> str:
    """Render the Markdown text of ``report.md``.

    Parameters
    ----------
    result : FitResult
        The fit.
    date : str
        The date written into the text (ISO format).
    """
    from pam_axis.provenance import version_line

    out = [f"# {result.title}", "", f"{identified_source(result.files, date)}; {version_line()}.", ""]
    out.extend(f"- {note}" for note in result.notes)
    out += [
        "",
        "## Parameters",
        "",
        "| parameter | symbol | start value | identified value | standard error | unit |",
        "|---|---|---|---|---|---|",
    ]
    for e in result.estimates:
        se = _num(e.std_error) if e.kind != "given" else "(given)"
        out.append(f"| `{e.name}` | {e.symbol} | {_num(e.start)} | {_num(e.value)} | {se} | {e.unit} |")
    notes = [f"- {e.symbol}: {e.note}" for e in result.estimates if e.note]
    if notes:
        out += ["", *dict.fromkeys(notes)]
    unit = result.residual_unit
    out += [
        "",
        "## Residuals (measured - fitted)",
        "",
        f"- rms {result.residual_rms:.4g} {unit}, max {result.residual_max:.4g} {unit} over "
        f"{result.residuals.size} points.",
    ]
    fitted = result.fitted
    if len(fitted) > 1:
        corr = result.correlation
        out += ["", "## Correlation matrix of the fitted values", ""]
        out.append("| | " + " | ".join(e.symbol for e in fitted) + " |")
        out.append("|---" * (len(fitted) + 1) + "|")
        for i, e in enumerate(fitted):
            cells = [
                "" if j < i else ("-" if np.isnan(corr[i, j]) else f"{corr[i, j]:+.3f}")
                for j in range(len(fitted))
            ]
            out.append(f"| {e.symbol} | " + " | ".join(cells) + " |")
    out += ["", "## Warnings", ""]
    if result.warnings:
        out.extend(f"- {w}" for w in result.warnings)
    else:
        out.append(
            "- None: every fitted value is determined by the data and no two are correlated beyond 0.95."
        )
    out += ["", STANDARD_ERROR_NOTE, ""]
    return "\n".join(out)
