"""What a fit returns: the estimates with their standard errors and correlations, the residuals, the warnings.

Every estimate belongs to a field of a parameter dataclass of :mod:`pam_axis.twin.params` (``table`` is the
field of :class:`~pam_axis.twin.params.PlantParameters` that holds it, ``key`` the field name, ``index`` the
element of a tuple field), so that the result maps one to one onto a partial plant parameter file.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pam_axis.fields import field_spec
from pam_axis.twin.params import PlantParameters

#: How an estimate came about: fitted (in the covariance), derived from fitted ones, or given (not fitted).
KINDS = ("fitted", "derived", "given")
#: ``|correlation|`` above which two fitted parameters count as not separated by the data.
CORRELATION_WARNING = 0.95
#: Relative standard error above which a fitted parameter counts as not determined by the data.
RELATIVE_ERROR_WARNING = 0.5


@dataclass(frozen=True)
class Estimate:
    """One number of the parameter set, as identified.

    Attributes
    ----------
    table, key, index : str, str, int or None
        The parameter: ``PlantParameters.<table>.<key>[index]`` (index None for a scalar).
    symbol : str
        The paper's symbol (``alpha_2``, ``C_max``).
    start : float
        The value before the fit (the parameter set's), in the field's unit.
    value : float
        The identified value, in the field's unit.
    std_error : float
        Its standard error (0 for a given value, inf where the data do not determine it).
    kind : str
        One of :data:`KINDS`.
    note : str
        Where the value is not fitted, why (``b_0 = 1 - b_1 * 1 bar``).
    """

    table: str
    key: str
    index: int | None
    symbol: str
    start: float
    value: float
    std_error: float
    kind: str = "fitted"
    note: str = ""

    @property
    def name(self) -> str:
        """``table.key`` or ``table.key[index]``."""
        return f"{self.table}.{self.key}" + ("" if self.index is None else f"[{self.index}]")

    @property
    def unit(self) -> str:
        """The unit of the field, from its declaration in :mod:`pam_axis.twin.params`."""
        return field_unit(self.table, self.key)


@dataclass(frozen=True)
class FitResult:
    """The outcome of one identification.

    Attributes
    ----------
    characteristic : str
        ``"force"``, ``"volume"`` or ``"valve"``.
    title : str
        What was fitted, with the paper's equation.
    files : tuple[Path, ...]
        The bench files the fit used.
    estimates : tuple[Estimate, ...]
        Fitted, derived and given values, fitted ones first in the order of ``covariance``.
    covariance : numpy.ndarray
        Covariance of the fitted values, in their units (s^2 (J^T J)^-1).
    residuals : numpy.ndarray
        Measured minus fitted, one per data row, in ``residual_unit``.
    residual_unit : str
        Unit of the residuals as reported (``N``, ``cm^3``, ``g/s``).
    warnings : tuple[str, ...]
        Plain sentences about what the data cannot separate or determine.
    notes : tuple[str, ...]
        Other facts for the report (data ranges, conditioning, method).
    """

    characteristic: str
    title: str
    files: tuple[Path, ...]
    estimates: tuple[Estimate, ...]
    covariance: np.ndarray
    residuals: np.ndarray
    residual_unit: str
    warnings: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()

    @property
    def fitted(self) -> tuple[Estimate, ...]:
        """The fitted estimates, in the order of ``covariance``."""
        return tuple(e for e in self.estimates if e.kind == "fitted")

    @property
    def correlation(self) -> np.ndarray:
        """Correlation matrix of the fitted values (NaN where a standard error is 0 or infinite)."""
        se = np.sqrt(np.abs(np.diag(self.covariance)))
        with np.errstate(divide="ignore", invalid="ignore"):
            corr = self.covariance / np.outer(se, se)
        corr[~np.isfinite(corr)] = np.nan
        np.fill_diagonal(corr, 1.0)
        return corr

    @property
    def residual_rms(self) -> float:
        """Root mean square of the residuals, in ``residual_unit``."""
        return float(np.sqrt(np.mean(self.residuals**2)))

    @property
    def residual_max(self) -> float:
        """Largest absolute residual, in ``residual_unit``."""
        return float(np.max(np.abs(self.residuals)))

    def value(self, table: str, key: str) -> float | tuple[float, ...]:
        """Return the identified value of ``table.key``: a float, or a tuple for a tuple field.

        Parameters
        ----------
        table, key : str
            The parameter, as ``table.key`` in a parameter file.
        """
        found = sorted((e for e in self.estimates if (e.table, e.key) == (table, key)), key=_index)
        if not found:
            raise KeyError(f"{table}.{key} is not part of this result")
        if found[0].index is None:
            return found[0].value
        return tuple(e.value for e in found)

    def parameters(self, start: PlantParameters | None = None) -> PlantParameters:
        """``start`` (default: the parameter set) with the identified values put in; validated as usual.

        Parameters
        ----------
        start : PlantParameters, optional
            The parameter set the values are put into (default: the nominal set).
        """
        params = start or PlantParameters()
        for table in dict.fromkeys(e.table for e in self.estimates):
            keys = dict.fromkeys(e.key for e in self.estimates if e.table == table)
            group = getattr(params, table)
            group = dataclasses.replace(group, **{k: self.value(table, k) for k in keys})
            params = dataclasses.replace(params, **{table: group})
        return params


def _index(e: Estimate) -> int:
    return -1 if e.index is None else e.index


def field_unit(table: str, key: str) -> str:
    """Return the declared unit of ``PlantParameters.<table>.<key>``."""
    tables = {f.name: f for f in dataclasses.fields(PlantParameters)}
    if table not in tables:
        raise KeyError(f"no parameter table {table!r}")
    cls = tables[table].default_factory  # type: ignore[misc]
    fields = {f.name: f for f in dataclasses.fields(cls)}
    if key not in fields:
        raise KeyError(f"no parameter {table}.{key}")
    spec = field_spec(fields[key])
    return spec.unit if spec else ""


def separation_warnings(
    estimates: Sequence[Estimate], covariance: np.ndarray, *, threshold: float = CORRELATION_WARNING
) -> list[str]:
    """Plain warnings for fitted values that the data do not determine, or do not separate from each other."""
    fitted = [e for e in estimates if e.kind == "fitted"]
    out: list[str] = []
    for e in fitted:
        if not math.isfinite(e.std_error):
            out.append(f"{e.symbol} ({e.name}) is not determined by the data: nothing in them depends on it.")
        elif e.value != 0.0 and e.std_error > RELATIVE_ERROR_WARNING * abs(e.value):
            out.append(
                f"{e.symbol} ({e.name}) is poorly determined: standard error "
                f"{100.0 * e.std_error / abs(e.value):.0f} % of its value."
            )
    se = np.sqrt(np.abs(np.diag(covariance)))
    for i in range(len(fitted)):
        for j in range(i + 1, len(fitted)):
            if not (math.isfinite(se[i]) and math.isfinite(se[j])) or se[i] == 0.0 or se[j] == 0.0:
                continue
            rho = covariance[i, j] / (se[i] * se[j])
            if abs(rho) > threshold:
                out.append(
                    f"{fitted[i].symbol} and {fitted[j].symbol} are correlated {rho:+.3f}: the data "
                    "determine a combination of the two, not each one separately."
                )
    return out


def covariance_from_jacobian(jac: np.ndarray, residuals: np.ndarray) -> tuple[np.ndarray, int]:
    """s^2 (J^T J)^-1, s^2 = r.r / (N - rank), by SVD; directions the data do not see get infinite variance.

    Returns
    -------
    tuple[numpy.ndarray, int]
        (covariance, rank)
    """
    n, p = jac.shape
    _, sv, vt = np.linalg.svd(jac, full_matrices=False)
    tol = sv[0] * max(n, p) * np.finfo(float).eps * 1e3 if sv.size and sv[0] > 0 else 0.0
    keep = sv > tol
    rank = int(np.count_nonzero(keep))
    dof = max(n - rank, 1)
    s2 = float(residuals @ residuals) / dof
    inv = (vt[keep].T / sv[keep] ** 2) @ vt[keep]
    cov = s2 * inv
    if rank < p:
        null = vt[~keep]
        for i in range(p):
            if np.any(np.abs(null[:, i]) > 1e-6):
                cov[i, :] = np.nan
                cov[:, i] = np.nan
                cov[i, i] = math.inf
    return cov, rank


def with_std_errors(estimates: Sequence[Estimate], covariance: np.ndarray) -> list[Estimate]:
    """Pair the fitted ``estimates`` (covariance order) with ``std_error`` from the covariance's diagonal."""
    out = []
    for i, e in enumerate(estimates):
        var = covariance[i, i]
        se = math.sqrt(var) if math.isfinite(var) and var >= 0 else math.inf
        out.append(dataclasses.replace(e, std_error=se))
    return out


__all__ = [
    "Estimate",
    "FitResult",
    "covariance_from_jacobian",
    "field_unit",
    "separation_warnings",
    "with_std_errors",
]
