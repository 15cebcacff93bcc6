"""What ``pam-axis identify dynamics`` writes: ``identified.toml``, ``report.md`` and ``figure.png``."""

from __future__ import annotations

import datetime as _dt
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from pam_axis.twin.identification import structure as st
from pam_axis.twin.identification.dynamics import DynamicsFit, DynamicsSettings, Validation
from pam_axis.twin.identification.intervals import METHOD
from pam_axis.twin.identification.structure import StructureChoice
from pam_axis.twin.param_files import dump_parameters, field_meta, get_value, identified_source

IDENTIFIED_FILE = "identified.toml"
REPORT_FILE = "report.md"
FIGURE_FILE = "figure.png"

SE_NOTE = (
    "Standard errors and correlations are from the Jacobian at the solution, s^2 (J^T J)^-1. They assume "
    "white residuals; the residuals of a window are correlated in time (an error of its start state persists "
    "through it), so they are optimistic: read them as lower bounds."
)

RANGE_NOTE = (
    "The fit range of each parameter is the range a physical rig's value plausibly lies in, declared with "
    "the parameter (docs/parameters.md, fit ranges, with their sources), widened to include the start value. "
    "A value at a bound is what the range allowed, not what the data asked for."
)

ERRORS_HEADER = (
    "| parameters | position rms [mm] | position max [mm] | pressure rms [mbar] | pressure max [mbar] "
    "| scaled rms |"
)


def today() -> str:
    """Return the UTC date, ISO format."""
    return _dt.datetime.now(_dt.UTC).date().isoformat()


def identified_toml(
    fit: DynamicsFit,
    files: Sequence[str],
    date: str,
    structure: Mapping[str, str] | None = None,
    fixed: Sequence[str] = (),
) -> str:
    """Write the partial parameter file of the fitted values (and the structure's options, if one was set).

    ``fixed``: the keys held at their given values (``--fix``); they are written too, so that the file used as
    the controller's model has them, with the source ``given (--fix), not fitted``. The members of a pair the
    data do not separate say so in their source, with the combination that is identified.
    """
    names = [Path(f).name for f in files]
    se = fit.standard_error if fit.intervals is None else fit.intervals.recommended
    sources = {
        p.path: identified_source(names, date, s) for p, s in zip(fit.parameters, se.tolist(), strict=True)
    }
    header = (
        f"Identified by pam-axis identify dynamics from {' + '.join(names)} ({date}).\n"
        "Use it as the twin's plant (--plant, [plant] parameters) or as the controller's model\n"
        "(--controller-model, [controller] model)."
    )
    for c in fit.combinations:  # a member the data do not separate says what is identified instead
        if not c.separated:
            for m in c.combination.members:
                sources[m] += (
                    f"; not separately identified: {c.name} {c.value:.5g} {c.combination.unit}, "
                    f"{100 * c.level:g} % interval {c.lower:.4g}..{c.upper:.4g} (report.md)"
                )
    chosen = dict(structure or {})
    sources |= {k: f"chosen by pam-axis identify dynamics --structure, {date}" for k in chosen}
    given = [k for k in fixed if k not in fit.paths]
    sources |= {k: "given (--fix), not fitted" for k in given}
    return dump_parameters(fit.plant, keys=[*chosen, *given, *fit.paths], sources=sources, header=header)


def _g(x: float) -> str:
    return f"{x:.5g}" if math.isfinite(x) else "n/a"


def _errors_rows(label: str, e) -> str:
    return (
        f"| {label} | {1e3 * e.position_rms_m:.4g} | {1e3 * e.position_max_m:.4g} | "
        f"{1e-5 * e.pressure_rms_pa * 1e3:.4g} | {1e-5 * e.pressure_max_pa * 1e3:.4g} | {e.scaled_rms:.4g} |"
    )


def report_md(
    fit: DynamicsFit,
    files: Sequence[str],
    date: str,
    settings: DynamicsSettings,
    validation: Validation | None = None,
    engine: str = "",
    choice: StructureChoice | None = None,
    structure: Mapping[str, str] | None = None,
    fixed: Sequence[str] = (),
) -> str:
    """Write the fit's report (Markdown); with the structure comparison of ``--structure auto``.

    ``fixed``: the keys held at their given values (``--fix``), listed with them.
    """
    names = ", ".join(Path(f).name for f in files)
    lines = [
        "# Identified plant dynamics",
        "",
        f"From {names} ({date}): {fit.windows} windows of {fit.steps} control periods "
        f"({settings.window_s:g} s), each started from the measured state (encoder position, its rate by a "
        "centred Savitzky-Golay derivative, the two pressure sensors). Residual units: position "
        f"{1e3 * fit.scales[0]:g} mm, pressures {fit.scales[1]:g} Pa.",
        "",
        f"Optimiser: scipy least_squares (trf, bounds, x_scale='jac'), {fit.evaluations} residual "
        f"evaluations, {fit.simulated_windows} windows simulated, {fit.wall_time_s:.1f} s wall time"
        f"{f' on the {engine} engine' if engine else ''}; {fit.status}",
        "",
        "| parameter | start | identified | standard error | fit range | unit |",
        "|---|---|---|---|---|---|",
    ]
    for p, x, se in zip(fit.parameters, fit.value.tolist(), fit.standard_error.tolist(), strict=True):
        lines.append(
            f"| {p.path} | {_g(p.start)} | {_g(x)} | {_g(se)} | [{_g(p.lower)}, {_g(p.upper)}] | {p.unit} |"
        )
    lines += ["", RANGE_NOTE]
    if fixed:
        lines += [
            "",
            "**Given, not fitted** (`--fix`, the values of the `--plant` file or the defaults):",
            "",
        ]
        lines += [f"- {k} = {_g(float(get_value(fit.plant, k)))} {field_meta(k).bounds.unit}" for k in fixed]
    if fit.bound_flags:
        lines += ["", "**At a bound** (within 1 % of the fit range's width):", ""]
        lines += [f"- {w}" for w in fit.bound_flags]
    lines += ["", SE_NOTE, ""]
    iv = fit.intervals
    if iv is not None:
        level = f"{100 * iv.level:g} %"
        lines += [
            f"## Recommended intervals ({level})",
            "",
            f"| parameter | identified | {level} interval | se recommended | se block sandwich | "
            "se Jacobian | first half | second half | unit |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for i, p in enumerate(fit.parameters):
            lines.append(
                f"| {p.path} | {_g(fit.value[i])} | [{_g(iv.lower[i])}, {_g(iv.upper[i])}] | "
                f"{_g(iv.recommended[i])} | {_g(iv.block[i])} | {_g(iv.white[i])} | {_g(iv.halves[0, i])} | "
                f"{_g(iv.halves[1, i])} | {p.unit} |"
            )
        lines += [
            "",
            f"How they are made: {METHOD} ({iv.blocks} blocks of {iv.block_s:g} s). They allow residuals "
            "correlated within a block and a model that needs its parameters differently under other motion; "
            "a bias the same in every part of the recordings (a structure the model lacks, everywhere) they "
            "cannot see: compare structures for that.",
            "",
        ]
    lines += combinations_section(fit)
    lines += [
        "## Prediction errors over the windows",
        "",
        ERRORS_HEADER,
        "|---|---|---|---|---|---|",
        _errors_rows("start", fit.start_errors),
        _errors_rows("identified", fit.final_errors),
    ]
    if validation is not None:
        lines += [
            "",
            f"## Held-out recording: {Path(validation.source).name}",
            "",
            f"{validation.windows} windows replayed with the start and the identified parameters; the scaled "
            f"rms error is {validation.improvement:.3g} times smaller with the identified ones.",
            "",
            ERRORS_HEADER,
            "|---|---|---|---|---|---|",
            _errors_rows("start", validation.start),
            _errors_rows("identified", validation.identified),
        ]
    if len(fit.parameters) > 1:
        short = [p.path.split(".", 1)[1] for p in fit.parameters]
        lines += ["", "## Correlation matrix", "", "| | " + " | ".join(short) + " |"]
        lines.append("|---" * (len(short) + 1) + "|")
        for name, row in zip(short, fit.correlation.tolist(), strict=True):
            lines.append(f"| {name} | " + " | ".join(f"{r:+.2f}" for r in row) + " |")
    if structure:
        lines += [
            "",
            "## Structure",
            "",
            f"Fitted with {', '.join(f'{k} = {v}' for k, v in structure.items())}.",
        ]
    if choice is not None:
        lines += [
            "",
            "Candidates (each fitted with its hysteresis size, valve bandwidth and leakage), the held-out "
            "recording replayed in windows with each:",
            "",
            "| structure | parameters | window scaled rms | held-out scaled rms | BIC | weight |",
            "|---|---|---|---|---|---|",
        ]
        weights = choice.weights or (float("nan"),) * len(choice.candidates)
        for i, (c, w) in enumerate(zip(choice.candidates, weights, strict=True)):
            mark = " (chosen)" if i == choice.chosen else ""
            lines.append(
                f"| {st.describe(c.structure)}{mark} | {len(c.fit.parameters)} | "
                f"{c.fit.final_errors.scaled_rms:.4g} | {c.held_out:.4g} | {c.bic:.6g} | {w:.3g} |"
            )
        lines += ["", f"Chosen: {choice.reason}"]
        if iv is not None and iv.within is not None:
            lines += [
                "",
                f"The recommended intervals above are averaged over the {iv.structures} structures "
                "(Buckland et al. 1997): se = sum_i w_i sqrt(se_i^2 + (x_i - x)^2), x the chosen "
                "structure's value, w_i the weights of the table (quasi-likelihood BIC, variance inflation "
                f"c = {choice.inflation:.3g}), never narrower than the chosen structure's own; so a "
                "parameter the structures disagree about gets an interval that covers the disagreement.",
                "",
                "| parameter | se averaged over structures | se of the chosen structure alone |",
                "|---|---|---|",
            ]
            lines += [
                f"| {p.path} | {_g(a)} | {_g(b)} |"
                for p, a, b in zip(fit.parameters, iv.recommended.tolist(), iv.within.tolist(), strict=True)
            ]
    lines += ["", "## Warnings", ""]
    lines += [f"- {w}" for w in fit.warnings] or ["- none"]
    lines += ["", f"![windows]({FIGURE_FILE})", ""]
    return "\n".join(lines)


def combinations_section(fit: DynamicsFit) -> list[str]:
    """Return the report's section on what the data cannot separate: the combinations and their intervals.

    Each pair of :data:`~pam_axis.twin.identification.combinations.COMBINATIONS` whose members are both
    fitted: where the data do not separate them, the members are listed as not separately identifiable (with
    the correlation and the reason) and the combination as what is identified, with its interval.
    """
    if not fit.combinations:
        return []
    level = f"{100 * fit.combinations[0].level:g} %"
    lines = [
        "## Combinations: what the data determine where they do not separate two parameters",
        "",
        f"| combination | members | identified | {level} interval | se recommended | se block sandwich | "
        "se Jacobian | first half | second half | r of the members | separately identifiable | unit |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in fit.combinations:
        d = c.combination
        lines.append(
            f"| {d.name} ({d.formula}) | {', '.join(d.members)} | {_g(c.value)} | [{_g(c.lower)}, "
            f"{_g(c.upper)}] | {_g(c.recommended)} | {_g(c.block)} | {_g(c.white)} | {_g(c.halves[0])} | "
            f"{_g(c.halves[1])} | {c.correlation:+.3f} | {'yes' if c.separated else 'no: ' + c.why} | "
            f"{d.unit} |"
        )
    apart = [c for c in fit.combinations if not c.separated]
    if apart:
        lines += [
            "",
            "**Not separately identifiable** (the combination is what these recordings identify):",
            "",
        ]
        lines += [
            f"- {' and '.join(c.combination.members)} ({c.why}): {c.combination.reason}. Identified: "
            f"{c.name} = {_g(c.value)} {c.combination.unit}, {level} interval "
            f"[{_g(c.lower)}, {_g(c.upper)}]; "
            "the members' own values and intervals above are one split of it among many that fit as well."
            for c in apart
        ]
    if any(c.within is not None for c in fit.combinations):
        lines += [
            "",
            "With several structures, the recommended se is averaged over them like the parameters'.",
        ]
    return [*lines, ""]


def plot_fit(
    fit: DynamicsFit, path: Path, validation: Validation | None = None, max_seconds: float = 6.0
) -> None:
    """Draw ``figure.png``: the windows' predictions against the measurements, and the error per window.

    Position error, left pressure and its error over the first ``max_seconds`` of the first recording (start
    and identified values), and the scaled rms error of every window.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from pam_axis.scenarios.outputs.figure import plot_figure_atomic

    data = fit.data
    assert data is not None and fit.start_prediction is not None and fit.final_prediction is not None
    period = data.period
    steps = np.arange(1, data.batch.steps + 1) * period
    fig = Figure(figsize=(10, 11), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(4, 1, sharex=False)
    first = data.source == 0
    t0 = data.t_start[first][0]
    shown = np.flatnonzero(first & (data.t_start <= t0 + max_seconds))
    start, final, meas = fit.start_prediction, fit.final_prediction, data.measured
    panels = [
        ("z error [mm]", lambda pred, w: 1e3 * (pred[w, :, 0] - meas[w, :, 0]), None),
        ("p_left [bar]", lambda pred, w: 1e-5 * pred[w, :, 1], lambda w: 1e-5 * meas[w, :, 1]),
        ("p_left error [mbar]", lambda pred, w: 1e-2 * (pred[w, :, 1] - meas[w, :, 1]), None),
    ]
    for ax, (ylabel, value, measured) in zip(axes[:3], panels, strict=True):
        for n, w in enumerate(shown):
            t = data.t_start[w] + steps
            if measured is not None:
                ax.plot(t, measured(w), color="0.55", lw=2.4, label="measured" if n == 0 else None)
            ax.plot(t, value(start, w), color="tab:red", lw=1.0, label="start values" if n == 0 else None)
            ax.plot(t, value(final, w), color="tab:blue", lw=1.0, label="identified" if n == 0 else None)
        if measured is None:
            ax.axhline(0.0, color="0.55", lw=1.0)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.set_xlabel("t [s]")
    axes[0].set_title(
        f"Windows of {data.batch.steps * period:g} s from the measured state (first {max_seconds:g} s)"
    )
    axes[0].legend(loc="upper right", ncols=3, fontsize=8)
    axes[1].legend(loc="upper right", ncols=3, fontsize=8)
    ax = axes[3]
    scales = np.array([fit.scales[0], fit.scales[1], fit.scales[1]])
    for pred, color, label in (
        (fit.start_prediction, "tab:red", "start values"),
        (fit.final_prediction, "tab:blue", "identified"),
    ):
        rms = np.sqrt(np.mean(((pred - meas) / scales) ** 2, axis=(1, 2)))
        ax.semilogy(
            np.arange(len(rms)),
            rms,
            ".",
            color=color,
            ms=4,
            label=f"{label}: rms {np.sqrt(np.mean(rms**2)):.3g}",
        )
    ax.set_xlabel("window")
    ax.set_ylabel("scaled rms error per window")
    title = "Prediction error per window (all recordings)"
    if validation is not None:
        title += f"; held-out {Path(validation.source).name}: {validation.improvement:.3g}x smaller"
    ax.set_title(title)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    fig.set_dpi(100)
    plot_figure_atomic(fig, path)
