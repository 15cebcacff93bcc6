"""Tracking metrics of a closed-loop run, computed from its time series only.

Everything here reads the columns of the ``series`` of
:class:`pam_axis.scenarios.closed_loop.loop.LoopResult` (or of ``timeseries.csv``, which holds the same
columns), so the metrics of a run can be recomputed from its files.

Phases of the reference
-----------------------
The reference is *at rest* at sample i when neither ``z_ref_m`` nor ``p_mean_ref_pa`` changed from sample
i - 1 to sample i. The comparison is exact by default (tolerances :data:`REST_TOLERANCE_M`,
``REST_TOLERANCE_PA`` = 0): the planner holds its end points exactly, while a jerk-limited move changes
z_ref by only j dt^3 / 6 (0.2 nm for a sample 0.33 ms after the start of a 30 m/s^3 move). Recomputing from
``timeseries.csv`` therefore needs the values written with round-trip precision (``%.17g`` or ``repr``).
A non-finite reference is never at rest. The first sample counts as at rest. Each sample is then one of

- ``MOVING``: the reference changed since the previous sample;
- ``SETTLING``: at rest, but for less than ``rest_time_s`` since the sample at which the reference took its
  current value (its last change, or the first sample);
- ``STEADY``: at rest for at least ``rest_time_s`` (default 0.5 s, the paper's steady state).

So the sample at which a move ends (the first one equal to the target) is still ``MOVING``, and ``STEADY``
begins ``rest_time_s`` later.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping

import numpy as np

from pam_axis.errors import InputError
from pam_axis.scenarios.outputs import columns

#: Columns :func:`compute_metrics` reads.
REQUIRED_COLUMNS = columns.METRICS

#: Change of z_ref (m) and of p_mean_ref (Pa) between two samples up to which the reference counts as at rest.
REST_TOLERANCE_M = 0.0
REST_TOLERANCE_PA = 0.0

#: Slack on the rest-time comparison, s, so that times like k * 0.002 do not miss the bound by rounding.
_TIME_SLACK_S = 1e-9

_BAR = 1e5


class SampleClass(enum.IntEnum):
    """Phase of the reference at a sample (see the module docstring)."""

    MOVING = 0
    SETTLING = 1
    STEADY = 2


def _column(series: Mapping[str, np.ndarray], name: str) -> np.ndarray:
    if name not in series:
        raise InputError(f"series has no column {name!r}; it needs {', '.join(REQUIRED_COLUMNS)}")
    col = np.asarray(series[name], dtype=float)
    if col.ndim != 1:
        raise InputError(f"series column {name!r} must be 1-D, got shape {col.shape}")
    return col


def _check_lengths(columns: Mapping[str, np.ndarray]) -> int:
    lengths = {name: col.shape[0] for name, col in columns.items()}
    if len(set(lengths.values())) > 1:
        detail = ", ".join(f"{name}: {n}" for name, n in lengths.items())
        raise InputError(f"series columns have different lengths ({detail})")
    return next(iter(lengths.values()), 0)


def _rest_state(
    t_s: np.ndarray, z_ref_m: np.ndarray, p_mean_ref_pa: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """Return (changed, held): whether the reference changed into each sample, how long it has held."""
    cols = {"t_s": np.asarray(t_s, dtype=float), "z_ref_m": np.asarray(z_ref_m, dtype=float)}
    if p_mean_ref_pa is not None:
        cols["p_mean_ref_pa"] = np.asarray(p_mean_ref_pa, dtype=float)
    for name, col in cols.items():
        if col.ndim != 1:
            raise InputError(f"{name} must be 1-D, got shape {col.shape}")
    n = _check_lengths(cols)
    t = cols["t_s"]
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0.0):
        raise InputError("t_s must be finite and strictly increasing")
    changed = np.zeros(n, dtype=bool)
    for name, tol in (("z_ref_m", REST_TOLERANCE_M), ("p_mean_ref_pa", REST_TOLERANCE_PA)):
        if name in cols and n > 1:
            ref = cols[name]
            # a non-finite reference is never at rest (a comparison with NaN would say "unchanged")
            changed[1:] |= ~(np.abs(np.diff(ref)) <= tol) | ~np.isfinite(ref[1:])
    last_change = np.maximum.accumulate(np.where(changed, np.arange(n), 0)) if n else np.zeros(0, int)
    held = t - t[last_change]
    held[changed] = 0.0
    return changed, held


def rest_duration(
    t_s: np.ndarray, z_ref_m: np.ndarray, p_mean_ref_pa: np.ndarray | None = None
) -> np.ndarray:
    """Time (s) for which the reference has held its current value at each sample; 0 where it is moving.

    Parameters
    ----------
    t_s, z_ref_m : numpy.ndarray
        Sample times (s, strictly increasing) and the position reference (m).
    p_mean_ref_pa : numpy.ndarray, optional
        The mean-pressure reference (Pa); when given, it must be at rest too.
    """
    return _rest_state(t_s, z_ref_m, p_mean_ref_pa)[1]


def classify_samples(
    t_s: np.ndarray,
    z_ref_m: np.ndarray,
    p_mean_ref_pa: np.ndarray | None = None,
    rest_time_s: float = 0.5,
) -> np.ndarray:
    """Classify each sample as a :class:`SampleClass` (int8 array: 0 moving, 1 settling, 2 steady).

    Parameters
    ----------
    t_s, z_ref_m, p_mean_ref_pa : numpy.ndarray
        As in :func:`rest_duration`.
    rest_time_s : float
        Time at rest after which a sample is steady, s, >= 0.
    """
    if isinstance(rest_time_s, bool) or not np.isfinite(rest_time_s) or rest_time_s < 0.0:
        raise InputError(f"rest_time_s = {rest_time_s!r} s must be finite and >= 0")
    changed, held = _rest_state(t_s, z_ref_m, p_mean_ref_pa)
    classes = np.full(changed.shape, SampleClass.SETTLING, dtype=np.int8)
    classes[changed] = SampleClass.MOVING
    classes[~changed & (held >= rest_time_s - _TIME_SLACK_S)] = SampleClass.STEADY
    return classes


def class_intervals(t_s: np.ndarray, classes: np.ndarray) -> list[tuple[float, float, SampleClass]]:
    """Return the runs of equal class as ``(t_first, t_last, class)``, in time order (for shading figures)."""
    t = np.asarray(t_s, dtype=float)
    c = np.asarray(classes)
    if t.shape != c.shape or t.ndim != 1:
        raise InputError(f"t_s and classes must be 1-D of one length, got {t.shape} and {c.shape}")
    if t.size == 0:
        return []
    starts = np.concatenate([[0], np.flatnonzero(np.diff(c)) + 1])
    ends = np.concatenate([starts[1:] - 1, [t.size - 1]])
    return [(float(t[a]), float(t[b]), SampleClass(int(c[a]))) for a, b in zip(starts, ends, strict=True)]


def _max(values: np.ndarray) -> float:
    """Max of the values, NaN when there are none; NaN in the values propagates (a diverged run shows)."""
    return float(np.max(values)) if values.size else float("nan")


def compute_metrics(series: Mapping[str, np.ndarray], rest_time_s: float = 0.5) -> dict[str, float | bool]:
    """Tracking errors and NMPC step times of one run.

    Parameters
    ----------
    series : mapping of str to numpy.ndarray
        The run's columns; :data:`REQUIRED_COLUMNS` are read, others are ignored.
    rest_time_s : float
        Time at rest after which a sample is steady, s (0.5 s, the paper's steady state).

    Returns
    -------
    dict
        ``max_position_error_m``, ``rms_position_error_m`` (all samples), ``max_position_error_moving_m``,
        ``max_position_error_steady_m``, ``max_mean_pressure_error_moving_bar``,
        ``max_mean_pressure_error_steady_bar`` (absolute errors, m and bar), ``nmpc_step_time_median_s``,
        ``nmpc_step_time_p99_s``, ``nmpc_step_time_max_s`` (over the finite entries of ``nmpc_time_s``),
        ``samples_moving``, ``samples_steady`` (counts), ``has_steady_samples`` (bool).
        A maximum over an empty set of samples is NaN: no moving samples (a reference that never moves),
        no steady samples (never at rest for ``rest_time_s``, or an empty series), no finite NMPC time.
        NaN in the run's values propagates into the maxima, so a diverged run is not reported as good.

    Raises
    ------
    ValueError
        A required column missing or not 1-D, columns of different lengths, ``t_s`` not increasing.
    """
    cols = {name: _column(series, name) for name in REQUIRED_COLUMNS}
    _check_lengths(cols)
    classes = classify_samples(cols["t_s"], cols["z_ref_m"], cols["p_mean_ref_pa"], rest_time_s)
    moving = classes == SampleClass.MOVING
    steady = classes == SampleClass.STEADY

    e_z = np.abs(cols["z_m"] - cols["z_ref_m"])
    e_p = np.abs(cols["p_mean_pa"] - cols["p_mean_ref_pa"]) / _BAR
    times = cols["nmpc_time_s"]
    times = times[np.isfinite(times)]
    median, p99, worst = (
        (float(np.median(times)), float(np.percentile(times, 99)), float(np.max(times)))
        if times.size
        else (float("nan"),) * 3
    )
    return {
        "max_position_error_m": _max(e_z),
        "max_position_error_moving_m": _max(e_z[moving]),
        "max_position_error_steady_m": _max(e_z[steady]),
        "rms_position_error_m": float(np.sqrt(np.mean(e_z**2))) if e_z.size else float("nan"),
        "max_mean_pressure_error_moving_bar": _max(e_p[moving]),
        "max_mean_pressure_error_steady_bar": _max(e_p[steady]),
        "nmpc_step_time_median_s": median,
        "nmpc_step_time_p99_s": p99,
        "nmpc_step_time_max_s": worst,
        "samples_moving": int(np.count_nonzero(moving)),
        "samples_steady": int(np.count_nonzero(steady)),
        "has_steady_samples": bool(np.any(steady)),
    }
