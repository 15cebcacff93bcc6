"""Plant parameters from rig recordings: prediction error over short windows (``pam-axis identify dynamics``).

The axis is open-loop unstable (the rocker is an inverted pendulum), so a long open-loop simulation of a
recording drifts away from it for any parameter error. Instead the recording is cut into short windows
(0.1..0.3 s); each starts from the measured state - the encoder position, its rate by a centred
Savitzky-Golay derivative (``scipy.signal.savgol_filter``, ``deriv=1``), the two pressure sensors - and the
twin is driven through it with the recorded valve commands (:mod:`pam_axis.twin.identification.windows`).

The residuals are the predicted minus the measured position and pressures after every control period, scaled
so that neither channel dominates by its unit: the position by ``position_scale_m`` (default 0.1 mm, ten
encoder counts: about what an error of the start rate leaves over a window), the pressures by the sensor
noise (``sensors.pressure_noise``, 5 mbar). ``scipy.optimize.least_squares`` (``method="trf"``, bounds,
``x_scale="jac"``) minimises their sum of squares. Its Jacobian is a forward difference; the perturbed
parameter sets are simulated together, the windows split into chunks that run in parallel on the sweep
engines (:func:`pam_axis.scenarios.engines.open_executor`).

Standard errors and correlations come from the Jacobian at the solution, cov = s^2 (J^T J)^-1 with s^2 the
residual variance. They assume white residuals; the residuals of a window are correlated in time (a start
error persists through the window), so the standard errors are optimistic - treat them as a lower bound. The
intervals the report recommends do not assume it: a block sandwich covariance and the spread between the
halves of the recordings (:mod:`pam_axis.twin.identification.intervals`).

The bounds of the fit are the parameters' declared fit ranges (the range a physical rig's value plausibly lies
in, ``FieldSpec.fit_range`` of :mod:`pam_axis.fields`); a value within 1 % of its range's width of a bound is
flagged (:func:`at_bounds`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from pam_axis.errors import InputError
from pam_axis.fields import Style, check_fields, declare
from pam_axis.twin.identification.combinations import CombinationEstimate, combinations_of
from pam_axis.twin.identification.intervals import Intervals, intervals

if TYPE_CHECKING:  # SciPy, MuJoCo and the compiled plant are imported where they are used, not at import:
    # checking a command line's keys and recordings needs none of them
    from pam_axis.twin.identification.windows import WindowBatch
from pam_axis.twin.param_files import apply_tables, field_meta, get_value, numeric_keys
from pam_axis.twin.params import PlantParameters
from pam_axis.twin.recording import Recording
from pam_axis.validation import Bounds

#: The default fit set: what recordings can tell (identification notes of the project's parameters document).
DEFAULT_FIT = (
    "muscle.polytropic_exponent",
    "valve.sonic_conductance",
    "valve.critical_ratio",
    "friction.carriage_coulomb",
    "friction.carriage_viscous",
    "friction.carriage_smoothing",
    "friction.pivot_coulomb",
    "mechanics.carriage_mass",
    "muscle.force_scale",
)
#: ``|correlation|`` above which two fitted parameters are reported as not separated by the data.
CORRELATION_WARNING = 0.9
#: Relative standard error above which a parameter is reported as poorly determined.
RELATIVE_SE_WARNING = 0.25
#: A value closer to a bound than this fraction of its fit range's width is flagged as at that bound.
BOUND_MARGIN = 0.01


class IdentificationError(InputError):
    """Data or settings an identification cannot use; the message is one line."""


#: How :class:`DynamicsSettings` reports a bad value:
#: ``window_s = 5.0 is out of range: accepted [0.02, 1] s``.
DYNAMICS_STYLE = Style(error=IdentificationError, store=False, accepted=True)


@dataclass(frozen=True)
class DynamicsSettings:
    """Settings of the window fit (SI); each field declared once (:func:`pam_axis.fields.declare`).

    Attributes
    ----------
    window_s : window length, s (0.1..0.3 s: short enough that the unstable open loop stays near the data).
    stride_s : time between window starts, s (default: the window length, windows side by side).
    position_scale_m : residual unit of the position, m.
    pressure_scale_pa : residual unit of the pressures, Pa (None: the sensors' noise of the start set).
    rate_window_s : length of the centred Savitzky-Golay window of the start rate, s.
    history_periods : control periods of commands before a window that set its spools' start.
    max_evaluations : bound on the optimiser's cost evaluations (``max_nfev``; a Jacobian on top of each).
    relative_step : forward-difference step relative to the parameter (or to its range if it is 0).
    cost_tolerance : stop when an iteration lowers the cost by less than this fraction.
    block_s : length of the blocks of consecutive windows of the block sandwich covariance, s
        (:mod:`pam_axis.twin.identification.intervals`).
    level : coverage level of the recommended intervals.
    path_s : length of the measured path before each window that sets its Dahl hysteresis state, s.
    """

    window_s: float = declare(0.2, "float", Bounds(0.02, 1.0, unit="s"), doc="window length")
    stride_s: float | None = declare(
        None,
        "float",
        Bounds(0.0, 10.0, lo_open=True, unit="s"),
        optional=True,
        doc="time between window starts (None: the window length)",
    )
    position_scale_m: float = declare(
        1.0e-4, "float", Bounds(0.0, 0.01, lo_open=True, unit="m"), doc="residual unit of the position"
    )
    pressure_scale_pa: float | None = declare(
        None,
        "float",
        Bounds(0.0, 1e5, lo_open=True, unit="Pa"),
        optional=True,
        doc="residual unit of the pressures (None: the sensors' noise)",
    )
    rate_window_s: float = declare(
        0.042, "float", Bounds(0.004, 0.5, unit="s"), doc="Savitzky-Golay window of the start rate"
    )
    history_periods: int = declare(
        8, "int", Bounds(1, 100), doc="control periods of commands that set the spools' start"
    )
    max_evaluations: int = declare(40, "int", Bounds(2, 1000), doc="bound on the cost evaluations")
    relative_step: float = declare(1.0e-3, "float", Bounds(1e-7, 0.1), doc="forward-difference step")
    cost_tolerance: float = declare(
        1.0e-3, "float", Bounds(1e-12, 0.1), doc="relative cost decrease below which the fit stops"
    )
    block_s: float = declare(
        1.0, "float", Bounds(0.02, 100.0, unit="s"), doc="block length of the sandwich covariance"
    )
    level: float = declare(
        0.95, "float", Bounds(0.5, 0.999), doc="coverage level of the recommended intervals"
    )
    path_s: float = declare(
        0.5, "float", Bounds(0.002, 10.0, unit="s"), doc="measured path that sets a window's Dahl state"
    )

    def __post_init__(self) -> None:
        check_fields(self, "", DYNAMICS_STYLE)


@dataclass(frozen=True)
class FitParameter:
    """One fitted parameter: its ``table.key``, start value, bounds and unit."""

    path: str
    start: float
    lower: float
    upper: float
    unit: str


def fit_parameters(base: PlantParameters, paths: Sequence[str]) -> list[FitParameter]:
    """Declare the fitted parameters with their start values (from ``base``) and bounds.

    The bounds are the range a physical rig's value plausibly lies in, declared with the key
    (``FieldSpec.fit_range`` of :mod:`pam_axis.fields`, documented with its source in
    ``docs/parameters.md``), else the key's accepted range; they do not depend on the start value. A start
    outside the plausible range (a user's plant file) widens it to include the start.

    Raises
    ------
    IdentificationError
        An unknown or non-numeric key, a key named twice.
    """
    allowed = numeric_keys()
    out = []
    for path in paths:
        if path not in allowed:
            raise IdentificationError(
                f"--fit {path}: not a numeric key of the parameter set (e.g. {', '.join(DEFAULT_FIT[:3])})"
            )
        if any(p.path == path for p in out):
            raise IdentificationError(f"--fit {path}: named twice")
        spec = field_meta(path)
        declared = spec.bounds
        start = float(get_value(base, path))
        lo, hi = spec.search_range
        lo, hi = min(lo, start), max(hi, start)
        if declared.lo_open and lo == declared.lo:
            lo = lo + 1e-9 * max(abs(hi - lo), 1e-12)
        if not lo <= start <= hi:
            raise IdentificationError(f"{path} = {start!r}: the start value lies outside its range")
        out.append(FitParameter(path=path, start=start, lower=lo, upper=hi, unit=declared.unit))
    if not out:
        raise IdentificationError("--fit: name at least one parameter")
    return out


def with_values(base: PlantParameters, parameters: Sequence[FitParameter], x: np.ndarray) -> PlantParameters:
    """Return ``base`` with the fitted parameters set to ``x`` (validated by the dataclasses)."""
    tables: dict[str, dict[str, float]] = {}
    for p, value in zip(parameters, np.asarray(x, float).tolist(), strict=True):
        table, _, name = p.path.partition(".")
        tables.setdefault(table, {})[name] = value
    return apply_tables(base, tables)


# ----------------------------------------------------------------------------------------------------------
# Windows from recordings
# ----------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class WindowData:
    """The windows of one or more recordings and what was measured in them.

    Attributes
    ----------
    batch : the windows to simulate.
    measured : (W, N, 3) the readings after each period (z, p_left, p_right).
    t_start : (W,) the start time of each window in its recording, s.
    source : (W,) index of the recording each window is from.
    period : the control period, s.
    """

    batch: WindowBatch
    measured: np.ndarray
    t_start: np.ndarray
    source: np.ndarray
    period: float

    def __len__(self) -> int:
        return len(self.batch)


def check_excitation(rec: Recording) -> None:
    """Refuse a recording without motion or valve activity (nothing to identify from)."""
    if np.ptp(rec.z) < 5e-3:
        raise IdentificationError(
            f"{rec.source}: no excitation: the carriage moves only {1e3 * np.ptp(rec.z):.3g} mm "
            "(record the 'identification' scenario)"
        )
    for name, v in (("valve_left_v", rec.valve_left), ("valve_right_v", rec.valve_right)):
        if np.std(v) < 0.02:
            raise IdentificationError(f"{rec.source}: no excitation: {name} is constant")


def recording_windows(
    recordings: Sequence[Recording], params: PlantParameters, settings: DynamicsSettings
) -> WindowData:
    """Cut the recordings into windows started from their measured states.

    Raises
    ------
    IdentificationError
        A recording sampled at another period than the plant's control period, too short for one window, or
        without excitation.
    """
    from scipy.signal import savgol_filter

    from pam_axis.twin.identification.windows import WindowBatch

    period = params.simulation.control_period
    n = round(settings.window_s / period)
    stride = max(1, round((settings.stride_s or settings.window_s) / period))
    h = settings.history_periods
    half = max(2, round(0.5 * settings.rate_window_s / period))
    m = round(settings.path_s / period)
    starts, hist, volts, meas, t0, src, path = [], [], [], [], [], [], []
    for i, rec in enumerate(recordings):
        if not math.isclose(rec.period, period, rel_tol=1e-6):
            raise IdentificationError(
                f"{rec.source}: sampled every {rec.period:g} s, the plant's control period is {period:g} s"
            )
        check_excitation(rec)
        z_dot = savgol_filter(rec.z, 2 * half + 1, 3, deriv=1, delta=period)
        v = np.column_stack([rec.valve_left, rec.valve_right])
        y = np.column_stack([rec.z, rec.p_left, rec.p_right])
        first = max(h, half)
        last = len(rec) - n - 1 - half
        if last < first:
            raise IdentificationError(
                f"{rec.source}: {rec.duration:.3g} s is too short for one {settings.window_s:g} s window"
            )
        for k in range(first, last + 1, stride):
            starts.append((rec.z[k], z_dot[k], rec.p_left[k], rec.p_right[k]))
            hist.append(v[k - h : k])
            path.append(
                np.concatenate([np.full(max(0, m - 1 - k), rec.z[0]), rec.z[max(0, k + 1 - m) : k + 1]])
            )
            volts.append(v[k : k + n])
            meas.append(y[k + 1 : k + n + 1])
            t0.append(rec.t[k])
            src.append(i)
    batch = WindowBatch(
        np.asarray(starts, float), np.asarray(hist, float), np.asarray(volts, float), np.asarray(path, float)
    )
    return WindowData(
        batch=batch,
        measured=np.asarray(meas, float),
        t_start=np.asarray(t0, float),
        source=np.asarray(src, int),
        period=period,
    )


# ----------------------------------------------------------------------------------------------------------
# Evaluation on the engines
# ----------------------------------------------------------------------------------------------------------


class WindowEvaluator:
    """Simulates parameter sets over the windows, split into chunks that run in parallel on an executor.

    Parameters
    ----------
    data : the windows.
    executor : an executor of :func:`pam_axis.scenarios.engines.open_executor` (its workers have the
        twin's callbacks installed); None: in this process.
    chunks : pieces the windows are split into (default: 2 per worker of a pool, 1 in process).
    """

    def __init__(self, data: WindowData, executor: Executor | None = None, chunks: int | None = None) -> None:
        self.data = data
        self.executor = executor
        self.pieces = data.batch.split(chunks or (1 if executor is None else 4))
        self.simulated_windows = 0
        self.wall_time_s = 0.0

    def predict(self, param_sets: Sequence[PlantParameters]) -> np.ndarray:
        """Predictions (P, W, N, 3) for each parameter set."""
        from pam_axis.twin.identification.windows import simulate_parameter_sets

        t0 = time.perf_counter()
        if self.executor is None:
            parts = [simulate_parameter_sets(param_sets, piece) for piece in self.pieces]
        else:
            futures = [
                self.executor.submit(simulate_parameter_sets, list(param_sets), p) for p in self.pieces
            ]
            parts = [f.result() for f in futures]
        self.wall_time_s += time.perf_counter() - t0
        self.simulated_windows += len(param_sets) * len(self.data)
        return np.concatenate(parts, axis=1)


def scaled_errors(prediction: np.ndarray, measured: np.ndarray, scales: tuple[float, float]) -> np.ndarray:
    """(W, N, 3) prediction errors in residual units: position / scales[0], pressures / scales[1]."""
    err = prediction - measured
    return err / np.array([scales[0], scales[1], scales[1]])


@dataclass(frozen=True)
class ChannelErrors:
    """Prediction errors of a parameter set over a set of windows (SI)."""

    position_rms_m: float
    position_max_m: float
    pressure_rms_pa: float
    pressure_max_pa: float
    scaled_rms: float

    @classmethod
    def of(cls, prediction: np.ndarray, measured: np.ndarray, scales: tuple[float, float]) -> ChannelErrors:
        """Compute the errors of predictions (W, N, 3) against measurements, in the residual ``scales``."""
        err = prediction - measured
        ez, ep = err[..., 0], err[..., 1:]
        return cls(
            position_rms_m=float(np.sqrt(np.mean(ez**2))),
            position_max_m=float(np.max(np.abs(ez))),
            pressure_rms_pa=float(np.sqrt(np.mean(ep**2))),
            pressure_max_pa=float(np.max(np.abs(ep))),
            scaled_rms=float(np.sqrt(np.mean(scaled_errors(prediction, measured, scales) ** 2))),
        )


# ----------------------------------------------------------------------------------------------------------
# The fit
# ----------------------------------------------------------------------------------------------------------


@dataclass
class DynamicsFit:
    """Outcome of :func:`identify_dynamics`.

    Attributes
    ----------
    parameters : the fitted parameters (start values, bounds).
    value : identified values (SI), in the order of ``parameters``.
    standard_error : their standard errors from the Jacobian (optimistic: see the module docstring).
    intervals : standard errors that do not assume white residuals and the recommended intervals
        (:mod:`pam_axis.twin.identification.intervals`).
    correlation : their correlation matrix.
    start_errors, final_errors : prediction errors over the windows with the start and identified values.
    plant : the start parameter set with the identified values.
    base : the start parameter set.
    windows, steps : number of windows and periods per window.
    scales : residual units (position m, pressure Pa).
    evaluations : residual evaluations (each Jacobian counted as one).
    simulated_windows : windows simulated in all.
    wall_time_s : wall time of the fit, s.
    status : the optimiser's message.
    warnings : plain warnings (values at a bound first, inseparable or poorly determined parameters).
    bound_flags : the values at a bound (:func:`at_bounds`), also the first of ``warnings``.
    start_prediction, final_prediction : (W, N, 3) predictions, for the figure.
    data : the windows and their measurements.
    combinations : the combinations of fitted parameters the data determine where they cannot separate
        them, with their intervals (:mod:`pam_axis.twin.identification.combinations`).
    """

    parameters: list[FitParameter]
    value: np.ndarray
    standard_error: np.ndarray
    correlation: np.ndarray
    start_errors: ChannelErrors
    final_errors: ChannelErrors
    plant: PlantParameters
    base: PlantParameters
    windows: int
    steps: int
    scales: tuple[float, float]
    evaluations: int
    simulated_windows: int
    wall_time_s: float
    status: str
    intervals: Intervals | None = None
    warnings: list[str] = field(default_factory=list)
    bound_flags: list[str] = field(default_factory=list)
    start_prediction: np.ndarray | None = None
    final_prediction: np.ndarray | None = None
    data: WindowData | None = None
    combinations: tuple[CombinationEstimate, ...] = ()

    @property
    def paths(self) -> list[str]:
        """The fitted ``table.key`` paths."""
        return [p.path for p in self.parameters]


def _scales(base: PlantParameters, settings: DynamicsSettings) -> tuple[float, float]:
    p_scale = settings.pressure_scale_pa
    if p_scale is None:
        p_scale = base.sensors.pressure_noise if base.sensors.pressure_noise > 0.0 else 500.0
    return settings.position_scale_m, p_scale


def covariance(jac: np.ndarray, s2: float) -> np.ndarray:
    """Compute s^2 (J^T J)^-1 from the singular values of J with its columns normalised.

    The parameters' units differ by ten orders of magnitude; a direction the data do not see gets an infinite
    variance.
    """
    norms = np.linalg.norm(jac, axis=0)
    scale = np.where(norms > 0.0, norms, 1.0)
    _, sv, vt = np.linalg.svd(jac / scale, full_matrices=False)
    seen = sv > max(sv[0], 1e-300) * 1e-10 if sv.size else sv.astype(bool)
    cov = (vt[seen].T / sv[seen] ** 2) @ vt[seen]
    blind = (np.abs(vt[~seen]).max(axis=0) > 1e-6) if (~seen).any() else np.zeros(len(norms), bool)
    blind |= norms == 0.0
    cov[np.ix_(blind, blind)] = np.inf
    return s2 * cov / np.outer(scale, scale)


def at_bounds(parameters: Sequence[FitParameter], value: np.ndarray) -> list[str]:
    """One line per value within :data:`BOUND_MARGIN` of its fit range's width of a bound.

    Such a value is what the range allowed, not what the data asked for: the rig's value may lie outside
    (or the model lacks what the data show, and the parameter makes up for it).
    """
    out = []
    for p, x in zip(parameters, np.asarray(value, float).tolist(), strict=True):
        for side, bound in _bounds_reached(p, x):
            out.append(
                f"{p.path} = {x:.4g} {p.unit} is at its {side} bound {bound:.4g} (fit range "
                f"[{p.lower:.4g}, {p.upper:.4g}] {p.unit}): the rig's value may lie beyond it"
            )
    return out


def _bounds_reached(p: FitParameter, x: float) -> list[tuple[str, float]]:
    """Return the (side, bound) pairs ``x`` is within :data:`BOUND_MARGIN` of its range's width of."""
    span = p.upper - p.lower
    if not math.isfinite(span):
        return []
    return [(s, b) for s, b in (("lower", p.lower), ("upper", p.upper)) if abs(x - b) <= BOUND_MARGIN * span]


def at_bound_mask(parameters: Sequence[FitParameter], value: np.ndarray) -> list[bool]:
    """For each parameter, whether its value is at a bound (the values :func:`at_bounds` flags)."""
    return [
        bool(_bounds_reached(p, x))
        for p, x in zip(parameters, np.asarray(value, float).tolist(), strict=True)
    ]


def fit_warnings(
    parameters: Sequence[FitParameter], value: np.ndarray, se: np.ndarray, corr: np.ndarray
) -> list[str]:
    """Plain warnings: values at a bound, pairs the data do not separate, poorly determined values.

    ``se`` are the standard errors a value is judged by: the recommended ones (:mod:`.intervals`), which allow
    for correlated residuals and a missing structure, not the Jacobian's alone.
    """
    out = at_bounds(parameters, value)
    n = len(parameters)
    for i in range(n):
        for j in range(i + 1, n):
            r = corr[i, j]
            if math.isfinite(r) and abs(r) > CORRELATION_WARNING:
                out.append(
                    f"{parameters[i].path} and {parameters[j].path} are strongly correlated (r = {r:+.3f}): "
                    "the data separate them poorly (their combined effect is well determined, each one "
                    "less so)"
                )
    for p, x, s in zip(parameters, value.tolist(), se.tolist(), strict=True):
        if not math.isfinite(s) or (x != 0.0 and s / abs(x) > RELATIVE_SE_WARNING) or (x == 0.0 and s > 0.0):
            out.append(f"{p.path} is poorly determined by these recordings (+-{s:.3g} {p.unit} on {x:.4g})")
    return out


def identify_dynamics(
    recordings: Sequence[Recording],
    base: PlantParameters,
    paths: Sequence[str] = DEFAULT_FIT,
    settings: DynamicsSettings | None = None,
    executor: Executor | None = None,
    progress: Callable[[str], None] | None = None,
) -> DynamicsFit:
    """Fit the plant parameters ``paths`` to rig recordings (see the module docstring).

    Parameters
    ----------
    recordings : validated recordings (:func:`pam_axis.twin.recording.read_recording`).
    base : the start parameter set (the defaults, or the user's plant file); the other values stay fixed.
    paths : the ``table.key`` paths to fit (numeric keys of the parameter file).
    settings : window and residual settings.
    executor : where the windows are simulated (None: in this process).
    progress : called with a one-line status after every residual evaluation.

    Raises
    ------
    IdentificationError
        Unusable recordings or keys (before anything is simulated).
    """
    settings = settings or DynamicsSettings()
    parameters = fit_parameters(base, paths)
    data = recording_windows(recordings, base, settings)
    scales = _scales(base, settings)
    evaluator = WindowEvaluator(data, executor)
    x0 = np.array([p.start for p in parameters])
    lower = np.array([p.lower for p in parameters])
    upper = np.array([p.upper for p in parameters])
    typical = np.where(x0 != 0.0, np.abs(x0), 1e-3 * np.where(np.isfinite(upper - lower), upper - lower, 1.0))
    steps = settings.relative_step * typical
    cache: dict[bytes, np.ndarray] = {}
    counter = {"evaluations": 0}
    t_start = time.perf_counter()

    def residuals_of(xs: Sequence[np.ndarray]) -> list[np.ndarray]:
        todo = [x for x in xs if x.tobytes() not in cache]
        if todo:
            pred = evaluator.predict([with_values(base, parameters, x) for x in todo])
            for x, p in zip(todo, pred, strict=True):
                cache[x.tobytes()] = scaled_errors(p, data.measured, scales).ravel()
            counter["evaluations"] += 1
            if progress is not None:
                best = min(float(np.sum(r**2)) for r in cache.values())
                progress(
                    f"evaluation {counter['evaluations']}: {len(todo)} parameter set(s) x "
                    f"{len(data)} windows, best cost {0.5 * best:.6g}, {time.perf_counter() - t_start:.1f} s"
                )
        return [cache[x.tobytes()] for x in xs]

    def fun(x: np.ndarray) -> np.ndarray:
        return residuals_of([np.asarray(x, float)])[0]

    def jac(x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, float)
        shifted = []
        for i in range(len(x)):
            h = steps[i] if x[i] + steps[i] <= upper[i] else -steps[i]
            xi = x.copy()
            xi[i] += h
            shifted.append(xi)
        r = residuals_of([x, *shifted])
        return np.column_stack(
            [(ri - r[0]) / (xi[i] - x[i]) for i, (ri, xi) in enumerate(zip(r[1:], shifted, strict=True))]
        )

    from scipy.optimize import least_squares

    result = least_squares(
        fun,
        x0,
        jac=jac,
        bounds=(lower, upper),
        method="trf",
        x_scale="jac",
        max_nfev=settings.max_evaluations,
        ftol=settings.cost_tolerance,
        xtol=1e-4,
        gtol=1e-8,
    )
    x = np.clip(result.x, lower, upper)
    r = fun(x)
    jm = jac(x)
    dof = max(r.size - len(x), 1)
    s2 = float(np.sum(r**2)) / dof
    cov = covariance(jm, s2)
    se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se, se)
    np.fill_diagonal(corr, 1.0)
    plant = with_values(base, parameters, x)
    pred = evaluator.predict([base, plant])
    # a value is judged by the interval that allows for correlated residuals, not by the Jacobian's alone
    honest = intervals(
        jm, r, x, se, data.t_start, data.source, settings.block_s, settings.level, (lower, upper)
    )
    return DynamicsFit(
        parameters=parameters,
        value=x,
        standard_error=se,
        correlation=corr,
        start_errors=ChannelErrors.of(pred[0], data.measured, scales),
        final_errors=ChannelErrors.of(pred[1], data.measured, scales),
        plant=plant,
        base=base,
        windows=len(data),
        steps=data.batch.steps,
        scales=scales,
        evaluations=counter["evaluations"],
        simulated_windows=evaluator.simulated_windows,
        wall_time_s=time.perf_counter() - t_start,
        status=str(result.message),
        intervals=honest,
        warnings=fit_warnings(parameters, x, honest.recommended, corr),
        bound_flags=at_bounds(parameters, x),
        start_prediction=pred[0],
        final_prediction=pred[1],
        data=data,
        combinations=combinations_of(
            [p.path for p in parameters],
            x,
            honest,
            cov,
            corr,
            plant,
            at_bound_mask(parameters, x),
            CORRELATION_WARNING,
        ),
    )


@dataclass(frozen=True)
class Validation:
    """Replay of a held-out recording in windows with the start and the identified parameter sets.

    Parameters
    ----------
    source : str
        The held-out recording.
    windows : int
        How many windows it was replayed in.
    start, identified : ChannelErrors
        The replay errors with the start and with the identified values.
    """

    source: str
    windows: int
    start: ChannelErrors
    identified: ChannelErrors

    @property
    def improvement(self) -> float:
        """Scaled rms error with the start values over that with the identified values."""
        return (
            self.start.scaled_rms / self.identified.scaled_rms if self.identified.scaled_rms > 0 else math.inf
        )


def validate(
    fit: DynamicsFit,
    recording: Recording,
    settings: DynamicsSettings | None = None,
    executor: Executor | None = None,
) -> Validation:
    """Replay a held-out recording in windows with the start and the identified parameters."""
    settings = settings or DynamicsSettings()
    data = recording_windows([recording], fit.base, settings)
    pred = WindowEvaluator(data, executor).predict([fit.base, fit.plant])
    return Validation(
        source=recording.source,
        windows=len(data),
        start=ChannelErrors.of(pred[0], data.measured, fit.scales),
        identified=ChannelErrors.of(pred[1], data.measured, fit.scales),
    )


__all__ = [
    "DEFAULT_FIT",
    "ChannelErrors",
    "DynamicsFit",
    "DynamicsSettings",
    "FitParameter",
    "IdentificationError",
    "Validation",
    "WindowData",
    "WindowEvaluator",
    "at_bound_mask",
    "at_bounds",
    "fit_parameters",
    "identify_dynamics",
    "recording_windows",
    "validate",
    "with_values",
]
