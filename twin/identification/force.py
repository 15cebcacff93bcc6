"""Force characteristic of the muscle, eq. (7), from static tensile-bench data.

The bench holds the muscle at a set of contractions dl_M (0..25 % of l_M) and pressure levels and reads the
force from a load cell (readings approached from both directions and averaged, so the hysteresis cancels).
Columns: ``contraction_m`` (dl_M >= 0), ``pressure_pa`` (absolute), ``force_n``. Only taut points belong in
the file: a slack muscle does not follow eq. (7).

Eq. (7) is linear in its coefficients for given (kappa, p_g): with kappa = dl_M / l_M and the gauge pressure
p_g in bar, as the parameter set writes it,

    F = (sum_{m=0..M} alpha_m kappa^m) p_g - sum_{n=0..N} beta_n kappa^n,

and the fit is plain linear least squares. The design matrix has its columns scaled to unit norm before the
solve (a Vandermonde matrix in kappa up to degree 4 is badly conditioned otherwise); standard errors and
correlations are s^2 (X^T X)^-1 unscaled back.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pam_axis.twin.identification.bench import BenchData, BenchDataError, read_bench
from pam_axis.twin.identification.result import (
    Estimate,
    FitResult,
    covariance_from_jacobian,
    separation_warnings,
    with_std_errors,
)
from pam_axis.twin.params import ATMOSPHERE_PA, BAR, Muscle

COLUMNS = ("contraction_m", "pressure_pa", "force_n")
#: The paper's polynomial degrees: alpha_m for m = 0..3, beta_n for n = 0..4 (also the most the parameter
#: set holds).
DEFAULT_DEGREES = (3, 4)
#: Distinct levels: contractions closer than 0.1 mm, pressures closer than 20 mbar count as one.
CONTRACTION_RESOLUTION_M = 1e-4
PRESSURE_RESOLUTION_PA = 2e3


def check_degrees(degrees: tuple[int, int]) -> tuple[int, int]:
    """``(M, N)`` if 0 <= M <= 3 and 0 <= N <= 4 (what :class:`~pam_axis.twin.params.Muscle` holds)."""
    m, n = degrees
    top_m, top_n = DEFAULT_DEGREES
    if not (0 <= m <= top_m and 0 <= n <= top_n):
        raise BenchDataError(
            f"--degrees {m},{n}: the force map holds alpha_m for m <= {top_m} and beta_n for n <= {top_n}"
        )
    return m, n


def n_coefficients(degrees: tuple[int, int]) -> int:
    """Count the fitted coefficients for polynomial degrees ``(M, N)``."""
    return degrees[0] + degrees[1] + 2


def read_force_bench(
    path: str | Path, muscle: Muscle | None = None, degrees: tuple[int, int] = DEFAULT_DEGREES
) -> BenchData:
    """Read and validate a force-bench file (see the module docstring).

    Raises :class:`~pam_axis.twin.identification.bench.BenchDataError` if it is not valid.

    Parameters
    ----------
    path : str or pathlib.Path
        The bench file.
    muscle : Muscle, optional
        The muscle whose length l_M and force map give the start values (default nominal).
    degrees : tuple of int, optional
        The polynomial degrees (m, n) of alpha_m and beta_n (default the paper's).
    """
    muscle = muscle or Muscle()
    degrees = check_degrees(degrees)
    data = read_bench(path, COLUMNS, min_rows=2 * n_coefficients(degrees))
    check_contraction(data, muscle)
    check_pressure(data)
    check_force_sign(data)
    levels = data.distinct("pressure_pa", PRESSURE_RESOLUTION_PA)
    if levels < 2:
        raise data.error(
            "no excitation: all points at one pressure level; eq. (7) needs at least 2 to separate "
            "Fbar(dl) p from f(dl)"
        )
    lengths = data.distinct("contraction_m", CONTRACTION_RESOLUTION_M)
    if lengths < max(degrees) + 1:
        raise data.error(
            f"no excitation: {lengths} distinct contraction(s); polynomials of degree {max(degrees)} need at "
            f"least {max(degrees) + 1}"
        )
    return data


def check_contraction(data: BenchData, muscle: Muscle) -> None:
    """dl_M >= 0 and not beyond the muscle's maximum contraction (with a 1 % margin)."""
    dl = data["contraction_m"]
    data.require("contraction_m", dl >= 0.0, "m is negative (dl_M >= 0: contraction from the rest length)")
    top = muscle.max_contraction * muscle.length
    data.require(
        "contraction_m",
        dl <= 1.01 * top,
        f"m is beyond the maximum contraction {top:g} m ({100 * muscle.max_contraction:g} % of "
        f"l_M = {muscle.length:g} m; --muscle-length-m)",
    )


def check_pressure(data: BenchData) -> None:
    """Absolute pressure in Pa: positive, and not a column of bar values."""
    p = data["pressure_pa"]
    data.require("pressure_pa", p > 0.0, "Pa: the pressure must be absolute and positive")
    if p.max() < 100.0:
        raise data.error(f"pressure_pa goes up to {p.max():g}: that looks like bar; give Pa (absolute)")


def check_force_sign(data: BenchData) -> None:
    """Refuse a negated force column: a muscle pulls, so most rows must read a tension (> 0 N)."""
    force = data["force_n"]
    slack = int(np.count_nonzero(force <= 0.0))
    if 2 * slack > len(force):
        raise data.error(
            f"force_n is 0 N or less in {slack} of {len(force)} rows: a muscle pulls (tension > 0 N); is the "
            "column negated?"
        )


def kappa_and_gauge_bar(dl: np.ndarray, p: np.ndarray, length: float) -> tuple[np.ndarray, np.ndarray]:
    """Relative contraction kappa = dl / l_M and gauge pressure p_g = (p - p_atm) / 1 bar."""
    return np.asarray(dl) / length, (np.asarray(p) - ATMOSPHERE_PA) / BAR


def force_map(
    alpha: tuple[float, ...], beta: tuple[float, ...], dl: np.ndarray, p: np.ndarray, length: float
) -> np.ndarray:
    """Eq. (7) in the parameter set's form, F [N] at dl [m] and ABSOLUTE p [Pa] (not clipped at 0)."""
    kappa, p_g = kappa_and_gauge_bar(dl, p, length)
    fbar = np.polynomial.polynomial.polyval(kappa, alpha)
    f = np.polynomial.polynomial.polyval(kappa, beta)
    return fbar * p_g - f


def design_matrix(kappa: np.ndarray, p_g: np.ndarray, degrees: tuple[int, int]) -> np.ndarray:
    """Columns kappa^m p_g (m = 0..M), then -kappa^n (n = 0..N)."""
    m, n = degrees
    cols = [kappa**i * p_g for i in range(m + 1)] + [-(kappa**i) for i in range(n + 1)]
    return np.column_stack(cols)


def fit_force(
    data: BenchData, muscle: Muscle | None = None, degrees: tuple[int, int] = DEFAULT_DEGREES
) -> FitResult:
    """Least squares of eq. (7) on validated bench data; ``muscle`` gives l_M and the start values.

    Parameters
    ----------
    data : BenchData
        Validated force-bench data (:func:`read_force_bench`).
    muscle : Muscle, optional
        The muscle whose length l_M and force map give the start values (default nominal).
    degrees : tuple of int, optional
        The polynomial degrees (m, n) of alpha_m and beta_n (default the paper's).
    """
    muscle = muscle or Muscle()
    m_deg, n_deg = check_degrees(degrees)
    kappa, p_g = kappa_and_gauge_bar(data["contraction_m"], data["pressure_pa"], muscle.length)
    force = data["force_n"]
    x = design_matrix(kappa, p_g, (m_deg, n_deg))
    scale = np.linalg.norm(x, axis=0)
    scale[scale == 0.0] = 1.0
    xs = x / scale
    coef_s, *_ = np.linalg.lstsq(xs, force, rcond=None)
    coef = coef_s / scale
    residuals = force - x @ coef
    cov_s, rank = covariance_from_jacobian(xs, residuals)
    cov = cov_s / np.outer(scale, scale)
    cond = float(np.linalg.cond(xs))

    text = f"{m_deg},{n_deg}"
    alpha, alpha_fixed = _coefficients("force_alpha", "alpha", muscle.force_alpha, coef[: m_deg + 1], text)
    beta, beta_fixed = _coefficients("force_beta", "beta", muscle.force_beta, coef[m_deg + 1 :], text)
    fitted = with_std_errors([*alpha, *beta], cov)
    fixed = [*alpha_fixed, *beta_fixed]
    length = Estimate(
        "muscle",
        "length",
        None,
        "l_M",
        Muscle().length,
        muscle.length,
        0.0,
        "given",
        "given: the length the contractions are relative to (--muscle-length-m)",
    )
    warnings = separation_warnings(fitted, cov)
    if warnings:
        warnings.append(
            "Correlated polynomial coefficients are usual for eq. (7): what the data determine is the force "
            f"curve, whose standard error is at most {_curve_error(x, cov):.2g} N at the measured points."
        )
    slack = int(np.count_nonzero(force <= 0.0))
    if slack:
        warnings.append(
            f"{slack} point(s) read 0 N or less: a slack muscle does not follow eq. (7); leave them out."
        )
    if rank < x.shape[1]:
        warnings.append(f"The design matrix has rank {rank} of {x.shape[1]}: reduce --degrees.")
    notes = (
        f"{len(data)} points, contraction {100 * kappa.min():.1f} .. {100 * kappa.max():.1f} % of "
        f"l_M = {muscle.length:g} m, pressure {data['pressure_pa'].min() / BAR:.2f} .. "
        f"{data['pressure_pa'].max() / BAR:.2f} bar absolute "
        f"({data.distinct('pressure_pa', PRESSURE_RESOLUTION_PA)} levels).",
        f"Fitted in kappa and gauge bar (the parameter set's units), columns scaled to unit norm: "
        f"condition number {cond:.3g}.",
    )
    return FitResult(
        characteristic="force",
        title="Force characteristic, eq. (7)",
        files=(data.path,),
        estimates=(*fitted, *fixed, length),
        covariance=cov,
        residuals=residuals,
        residual_unit="N",
        warnings=tuple(warnings),
        notes=notes,
    )


def _coefficients(
    key: str, symbol: str, start: tuple[float, ...], coef: np.ndarray, degrees: str
) -> tuple[list[Estimate], list[Estimate]]:
    """Estimates of the fitted coefficients of ``muscle.<key>`` and of those fixed at 0 above the degree."""
    fitted = [
        Estimate("muscle", key, i, f"{symbol}_{i}", start[i], float(c), 0.0) for i, c in enumerate(coef)
    ]
    fixed = [
        Estimate(
            "muscle",
            key,
            i,
            f"{symbol}_{i}",
            start[i],
            0.0,
            0.0,
            "given",
            f"{symbol}_{i} fixed at 0 (--degrees {degrees})",
        )
        for i in range(len(coef), len(start))
    ]
    return fitted, fixed


def _curve_error(x: np.ndarray, cov: np.ndarray) -> float:
    """Largest standard error of the fitted force over the rows of the design matrix ``x``."""
    if not np.all(np.isfinite(cov)):
        return float("inf")
    return float(np.sqrt(np.max(np.einsum("ij,jk,ik->i", x, cov, x))))
