"""``pam-axis identify dynamics REC.csv [REC.csv ...]``: plant parameters from rig recordings.

Fits plant parameters to rig recordings (``t_s, valve_left_v, valve_right_v, z_m, p_left_pa, p_right_pa``, as
``pam-axis run ... --recording`` writes them) by the prediction error over short windows started from the
measured state (:mod:`pam_axis.twin.identification.dynamics`). Writes ``identified.toml`` (a partial plant
parameter file: use it with ``--plant`` or ``--controller-model``), ``report.md`` and ``figure.png`` into
``--out DIR``, all or nothing (:func:`pam_axis.scenarios.cli.identify.write_outputs`). Everything is checked
before anything is simulated: bad data (missing column, NaN, time not increasing, too few rows, no
excitation) exits 2 with one line and writes nothing.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from typing import Any

from pam_axis.errors import InputError, input_context, shown
from pam_axis.limits import check_workers
from pam_axis.scenarios.cli.identify import OUTPUT_FILES, add_out_argument, write_outputs
from pam_axis.scenarios.cli.main import EXIT_OK


def add_dynamics_arguments(p: argparse.ArgumentParser) -> None:
    """Add the arguments of ``pam-axis identify dynamics``."""
    from pam_axis.scenarios.engines import ENGINES

    p.add_argument(
        "recordings", nargs="+", metavar="REC.csv", help="rig recordings (the fit uses all of them)"
    )
    add_out_argument(p)
    p.add_argument(
        "--fit",
        metavar="table.key,...",
        help="parameters to fit (default: polytropic exponent, valve conductance and critical ratio, "
        "carriage Coulomb and viscous friction and its smoothing speed, pivot friction, carriage mass, "
        "force-map scale)",
    )
    p.add_argument(
        "--fix",
        metavar="table.key,...",
        help="parameters held at their given values (of --plant, else the defaults), left out of the fit: "
        "e.g. mechanics.carriage_mass with the weighed carriage's mass in the --plant file (recordings "
        "nearly cannot separate the mass from the force-map scale)",
    )
    p.add_argument(
        "--validate", metavar="REC.csv", help="a held-out recording replayed with start and result"
    )
    p.add_argument(
        "--structure",
        metavar="auto|KEY=VALUE,...",
        help="the plant's structure: muscle.hysteresis_model=rate|dahl, valve.spool_model=second_order|"
        "first_order (also fits the hysteresis size, the valve's bandwidth and leakage); auto: every "
        "combination, chosen by the held-out error of --validate and BIC",
    )
    p.add_argument(
        "--plant", metavar="FILE.toml", help="start values: a plant parameter file (default: defaults)"
    )
    p.add_argument("--window-s", type=float, default=0.2, metavar="T", help="window length, s (0.2)")
    p.add_argument(
        "--stride-s", type=float, metavar="T", help="time between window starts, s (the window length)"
    )
    p.add_argument(
        "--position-scale-m",
        type=float,
        default=1e-4,
        metavar="X",
        help="residual unit of the position, m (1e-4)",
    )
    p.add_argument(
        "--max-evaluations", type=int, default=40, metavar="N", help="bound on residual evaluations (40)"
    )
    p.add_argument("--engine", choices=ENGINES, default="local", help="where the windows run (local)")
    p.add_argument("--workers", type=int, metavar="N", help="worker processes (default: one per core)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="a running Dask scheduler (with --engine dask)")
    p.set_defaults(handler=run_dynamics)


def run_dynamics(args: argparse.Namespace) -> int:
    """Check everything, fit, write the three files; returns the exit code."""
    # the options first, before SciPy, MuJoCo and numba are imported: a bad command line is refused at once
    check_workers(args.workers, args.engine, args.scheduler)
    if args.scheduler is not None and args.engine != "dask":
        raise InputError("--scheduler needs --engine dask")
    from pam_axis.twin.identification import dynamics as dyn
    from pam_axis.twin.identification import structure as st

    fixed = fixed_paths(args.fix)
    both = [k for k in fixed if args.fit is not None and k in fit_paths(args.fit, ())]
    if both:
        raise InputError(f"--fix {shown(both[0])}: also named in --fit; a key is fitted or given, not both")
    paths = [k for k in fit_paths(args.fit, dyn.DEFAULT_FIT) if k not in fixed]
    if not paths:
        raise InputError(f"--fix {shown(args.fix)}: leaves nothing to fit")
    if args.validate is not None:
        same = [f for f in args.recordings if _same_file(f, args.validate)]
        if same:
            raise InputError(
                f"--validate {shown(args.validate)}: is also a recording of the fit ({shown(same[0])}); a "
                "held-out recording must not be fitted"
            )
    twice = [f for i, f in enumerate(args.recordings) if any(_same_file(f, g) for g in args.recordings[:i])]
    if twice:
        raise InputError(f"{shown(twice[0])}: given twice; each recording counts once")
    structure = st.parse_structure(args.structure) if args.structure else None
    if structure == "auto" and args.validate is None:
        raise dyn.IdentificationError("--structure auto needs a held-out recording (--validate REC.csv)")
    settings = dyn.DynamicsSettings(
        window_s=args.window_s,
        stride_s=args.stride_s,
        position_scale_m=args.position_scale_m,
        max_evaluations=args.max_evaluations,
    )
    from pam_axis.scenarios.outputs.results import reserve_out_dir
    from pam_axis.twin.param_files import load_parameter_file
    from pam_axis.twin.params import PlantParameters
    from pam_axis.twin.recording import read_recording

    # ParameterFileError, RecordingError, IdentificationError, OutputError, EngineError: InputErrors
    base = load_parameter_file(args.plant) if args.plant else PlantParameters()
    if isinstance(structure, dict):
        base = st.with_structure(base, structure)
        paths = st.fit_keys(structure, base, paths, fixed)
    check_fit_ranges(base, dyn.fit_parameters(base, paths))
    # --out is checked, and held against other writers, before the recordings are read and during the fit
    reservation = reserve_out_dir(args.out, overwrite=args.overwrite, files=OUTPUT_FILES)
    try:
        vmax = base.valve.max_voltage
        recordings = [read_recording(f, vmax) for f in args.recordings]
        held_out = read_recording(args.validate, vmax) if args.validate else None
        dyn.recording_windows(recordings, base, settings)  # checks periods, lengths, excitation
        if held_out is not None:
            dyn.recording_windows([held_out], base, settings)
    except BaseException:
        reservation.release()
        raise
    from pam_axis.scenarios.engines import open_executor
    from pam_axis.scenarios.outputs.identification import dynamics_report as report

    def progress(text: str) -> None:
        print(f"identify dynamics: {text}", file=sys.stderr, flush=True)

    with reservation:
        with open_executor(args.engine, args.workers, args.scheduler) as executor:
            choice = None
            if structure == "auto":
                choice = st.identify_structure(
                    recordings, base, paths, held_out, settings, executor, progress, fixed=fixed
                )
                fit, validation = choice.best.fit, choice.best.validation
            else:
                fit = dyn.identify_dynamics(recordings, base, paths, settings, executor, progress=progress)
                validation = dyn.validate(fit, held_out, settings, executor) if held_out is not None else None
        chosen = choice.best.structure if choice is not None else structure or {}
        date = report.today()
        written = write_outputs(
            reservation,
            toml_text=report.identified_toml(fit, args.recordings, date, chosen, fixed),
            report_text=report.report_md(
                fit, args.recordings, date, settings, validation, args.engine, choice, chosen, fixed
            ),
            draw_figure=lambda path: report.plot_fit(fit, path, validation),
        )
    print(summary(fit, validation))
    if choice is not None:
        print(f"structure: {choice.reason}")
    print(f"results: {written}/ ({report.IDENTIFIED_FILE}, {report.REPORT_FILE}, {report.FIGURE_FILE})")
    if fit.bound_flags:
        print(f"at a bound ({len(fit.bound_flags)}): " + "; ".join(fit.bound_flags))
    return EXIT_OK


#: Tables whose keys ``--fit`` does not take: the integration settings and the sensors are not properties of
#: the dynamics a prediction error can identify.
NOT_FITTED_TABLES = ("simulation", "sensors")


def fit_paths(text: str | None, default: Sequence[str]) -> list[str]:
    """Return the keys of ``--fit KEY,...`` (``default`` when the option is not given).

    Raises
    ------
    InputError
        An empty list, or a key of :data:`NOT_FITTED_TABLES` (the keys themselves are checked by
        :func:`pam_axis.twin.identification.dynamics.fit_parameters`).
    """
    if text is None:
        return list(default)
    paths = [k.strip() for k in text.split(",") if k.strip()]
    if not paths:
        raise InputError(f"--fit {shown(text)}: name at least one parameter (e.g. {', '.join(default[:2])})")
    for path in paths:
        if path.partition(".")[0] in NOT_FITTED_TABLES:
            raise InputError(
                f"--fit {shown(path)}: the {path.partition('.')[0]} settings are not fitted (fit keys of "
                "mechanics, muscle, valve, supply or friction)"
            )
    return paths


def fixed_paths(text: str | None) -> list[str]:
    """Return the keys of ``--fix KEY,...`` (none when the option is not given).

    Raises
    ------
    InputError
        An empty list, a key that is not a numeric key of the parameter set, a key named twice.
    """
    if text is None:
        return []
    from pam_axis.twin.param_files import numeric_keys

    paths = [k.strip() for k in text.split(",") if k.strip()]
    if not paths:
        raise InputError(f"--fix {shown(text)}: name at least one parameter (e.g. mechanics.carriage_mass)")
    allowed = numeric_keys()
    for i, path in enumerate(paths):
        if path not in allowed:
            raise InputError(f"--fix {shown(path)}: not a numeric key of the parameter set")
        if path in paths[:i]:
            raise InputError(f"--fix {shown(path)}: named twice")
    return paths


def check_fit_ranges(base: Any, parameters: Sequence[Any]) -> None:
    """Refuse a fitted key whose range leaves the parameter set invalid (before the fit, not during it).

    Each parameter is set to each end of its range with the others at their start values; a combination the
    parameter set refuses (a rocker mass above what its inertia allows, ...) would stop the fit midway.
    """
    import numpy as np

    from pam_axis.twin.identification import dynamics as dyn

    start = np.array([p.start for p in parameters], float)
    for i, p in enumerate(parameters):
        for end in (p.lower, p.upper):
            x = start.copy()
            x[i] = end
            where = f"--fit {p.path} = {end:.4g} {p.unit} (an end of its range {p.lower:.4g}..{p.upper:.4g})"
            with input_context(where):
                dyn.with_values(base, parameters, x)


def _same_file(a: str, b: str) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.abspath(a) == os.path.abspath(b)


def summary(fit, validation) -> str:
    """Format the short table printed after a fit."""
    iv = fit.intervals
    head = f"{'parameter':<30} {'start':>11} {'identified':>11} {'+-se':>10}"
    rows = [f"{head} {'interval (recommended)':>24}  unit"]
    for i, p in enumerate(fit.parameters):
        x, se = float(fit.value[i]), float(fit.standard_error[i])
        band = "" if iv is None else f"[{iv.lower[i]:.5g}, {iv.upper[i]:.5g}]"
        rows.append(f"{p.path:<30} {p.start:>11.5g} {x:>11.5g} {se:>10.3g} {band:>24}  {p.unit}")
    e0, e1 = fit.start_errors, fit.final_errors
    rows.append(
        f"window errors: position rms {1e3 * e0.position_rms_m:.3g} -> {1e3 * e1.position_rms_m:.3g} mm, "
        f"pressure rms {e0.pressure_rms_pa / 100:.3g} -> {e1.pressure_rms_pa / 100:.3g} mbar"
    )
    if validation is not None:
        v0, v1 = validation.start, validation.identified
        rows.append(
            f"held-out {validation.source}: position rms {1e3 * v0.position_rms_m:.3g} -> "
            f"{1e3 * v1.position_rms_m:.3g} mm, pressure rms {v0.pressure_rms_pa / 100:.3g} -> "
            f"{v1.pressure_rms_pa / 100:.3g} mbar, scaled {validation.improvement:.3g}x smaller"
        )
    rows += [f"warning: {w}" for w in fit.warnings if w not in fit.bound_flags]
    return "\n".join(rows)
