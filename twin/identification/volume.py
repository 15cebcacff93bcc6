"""Volume characteristic of the muscle, eq. (5), from static bench data.

The bench (water displacement, or gas expansion into a known reference volume) holds the muscle at a set of
contractions and pressures. Columns: ``contraction_m`` (dl_M >= 0), ``pressure_pa`` (absolute),
``volume_m3``.

Eq. (5) is a product V = A(dl) B(p) with A(dl) = sum_{j=0..3} a_j dl^j and B(p) = b_0 + b_1 p. The product
has a scale ambiguity (c A and B / c give the same V); as in the parameter set it is pinned by
B(1 bar absolute) = 1, i.e. b_0 = 1 - b_1 * 1 bar, so the fit has five unknowns a_0..a_3, b_1. It is solved by
``scipy.optimize.least_squares`` in scaled units (x = dl / dl_max, p in bar, V in cm^3) from the linear fit
at b_1 = 0, with the analytic Jacobian; standard errors from s^2 (J^T J)^-1.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pam_axis.twin.identification.bench import BenchData, read_bench
from pam_axis.twin.identification.force import (
    CONTRACTION_RESOLUTION_M,
    PRESSURE_RESOLUTION_PA,
    check_contraction,
    check_pressure,
)
from pam_axis.twin.identification.result import (
    Estimate,
    FitResult,
    covariance_from_jacobian,
    separation_warnings,
    with_std_errors,
)
from pam_axis.twin.params import BAR, Muscle

COLUMNS = ("contraction_m", "pressure_pa", "volume_m3")
#: Degree of A(dl) in eq. (5).
DEGREE = 3
#: Pressure at which B(p) = 1 (the scale of eq. (5)), Pa absolute.
PIN_PRESSURE_PA = BAR
N_FITTED = DEGREE + 2
CM3 = 1e-6


def read_volume_bench(path: str | Path, muscle: Muscle | None = None) -> BenchData:
    """Read and validate a volume-bench file (see the module docstring); raises ``BenchDataError``.

    Parameters
    ----------
    path : str or pathlib.Path
        The bench file.
    muscle : Muscle, optional
        The muscle whose volume characteristic gives the start values (default nominal).
    """
    muscle = muscle or Muscle()
    data = read_bench(path, COLUMNS, min_rows=2 * N_FITTED)
    check_contraction(data, muscle)
    check_pressure(data)
    data.require("volume_m3", data["volume_m3"] > 0.0, "m^3 is not a volume (must be > 0)")
    if data["volume_m3"].max() > 1.0:
        raise data.error(f"volume_m3 goes up to {data['volume_m3'].max():g}: give m^3 (1 cm^3 = 1e-6 m^3)")
    lengths = data.distinct("contraction_m", CONTRACTION_RESOLUTION_M)
    if lengths < DEGREE + 1:
        raise data.error(
            f"no excitation: {lengths} distinct contraction(s); A(dl) of degree {DEGREE} needs at least "
            f"{DEGREE + 1}"
        )
    if data.distinct("pressure_pa", PRESSURE_RESOLUTION_PA) < 2:
        raise data.error("no excitation: all points at one pressure level; B(p) needs at least 2")
    return data


def volume_map(a: tuple[float, ...], b0: float, b1: float, dl: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Eq. (5): V [m^3] at dl [m] and ABSOLUTE p [Pa]."""
    return np.polynomial.polynomial.polyval(np.asarray(dl), a) * (b0 + b1 * np.asarray(p))


def fit_volume(data: BenchData, muscle: Muscle | None = None) -> FitResult:
    """Least squares of eq. (5) with B(1 bar) = 1 on validated bench data; ``muscle`` gives the start.

    Parameters
    ----------
    data : BenchData
        Validated volume-bench data (:func:`read_volume_bench`).
    muscle : Muscle, optional
        The muscle whose volume characteristic gives the start values (default nominal).
    """
    from scipy.optimize import least_squares

    muscle = muscle or Muscle()
    dl, p, v = data["contraction_m"], data["pressure_pa"], data["volume_m3"]
    dl_scale = float(dl.max()) or 1.0
    x = dl / dl_scale
    q = (p - PIN_PRESSURE_PA) / BAR  # B = 1 + beta q, beta = b_1 * 1 bar
    v_cm3 = v / CM3
    powers = np.column_stack([x**j for j in range(DEGREE + 1)])

    def model(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a_poly = powers @ theta[:-1]
        return a_poly * (1.0 + theta[-1] * q), a_poly

    def residual(theta: np.ndarray) -> np.ndarray:
        return model(theta)[0] - v_cm3

    def jacobian(theta: np.ndarray) -> np.ndarray:
        _, a_poly = model(theta)
        return np.column_stack([powers * (1.0 + theta[-1] * q)[:, None], a_poly * q])

    c0, *_ = np.linalg.lstsq(powers, v_cm3, rcond=None)
    sol = least_squares(residual, np.append(c0, 0.0), jac=jacobian, method="trf", x_scale="jac")
    theta = sol.x
    residuals_cm3 = -residual(theta)  # measured minus fitted
    cov_theta, _ = covariance_from_jacobian(jacobian(theta), residuals_cm3)
    # theta -> SI: a_j = c_j cm^3 / dl_scale^j, b_1 = beta / 1 bar.
    t = np.array([CM3 / dl_scale**j for j in range(DEGREE + 1)] + [1.0 / BAR])
    values = theta * t
    cov = cov_theta * np.outer(t, t)

    fitted = [
        Estimate("muscle", "volume_a", j, f"a_{j}", muscle.volume_a[j], float(values[j]), 0.0)
        for j in range(DEGREE + 1)
    ] + [Estimate("muscle", "volume_b1", None, "b_1", muscle.volume_b1, float(values[-1]), 0.0)]
    fitted = with_std_errors(fitted, cov)
    b1 = fitted[-1]
    b0 = Estimate(
        "muscle",
        "volume_b0",
        None,
        "b_0",
        muscle.volume_b0,
        1.0 - b1.value * PIN_PRESSURE_PA,
        b1.std_error * PIN_PRESSURE_PA,
        "derived",
        "derived: b_0 = 1 - b_1 * 1 bar, the scale of eq. (5) pinned by B(1 bar absolute) = 1",
    )
    warnings = separation_warnings(fitted, cov)
    if not sol.success:
        warnings.append(f"The least-squares solver stopped without converging: {sol.message}")
    notes = (
        f"{len(data)} points, contraction {1e3 * dl.min():.1f} .. {1e3 * dl.max():.1f} mm, pressure "
        f"{p.min() / BAR:.2f} .. {p.max() / BAR:.2f} bar absolute "
        f"({data.distinct('pressure_pa', PRESSURE_RESOLUTION_PA)} levels), volume "
        f"{v.min() / CM3:.1f} .. {v.max() / CM3:.1f} cm^3.",
        "Scale of the product A(dl) B(p) pinned by B(1 bar absolute) = 1 (b_0 derived from b_1).",
        f"Solver: {sol.nfev} evaluations, {sol.message}",
    )
    return FitResult(
        characteristic="volume",
        title="Volume characteristic, eq. (5)",
        files=(data.path,),
        estimates=(*fitted, b0),
        covariance=cov,
        residuals=residuals_cm3,
        residual_unit="cm^3",
        warnings=tuple(warnings),
        notes=notes,
    )
