"""Intervals of a window fit that account for correlated residuals and for what the model cannot represent.

The Jacobian's covariance s^2 (J^T J)^-1 assumes white residuals. The residuals of a window fit are not white:
an error of a window's start state persists through it, and what the model lacks (another hysteresis,
another valve lag) leaves errors that repeat wherever the motion repeats. Two estimates that do not assume it,
both from the Jacobian J and the residuals r at the solution (no refit):

- **block sandwich** (cluster-robust, HAC): cov = B (sum_c g_c g_c^T) B C / (C - 1), B = (J^T J)^-1,
  g_c = J_c^T r_c summed over a block c of consecutive windows of one recording (``block_s`` long), C blocks.
  It allows any correlation inside a block (Liang & Zeger 1986; the "cluster" form of the sandwich of
  White 1980 and Newey & West 1987);
- **halves**: one Gauss-Newton step from the solution on each half of every recording (the first and the
  second half in time), x_A and x_B; a parameter whose value the model needs differently in the two halves
  (because it makes up for a missing structure, under other motion) shows it as a spread ``|x_A - x_B| / 2``.

The recommended standard error is sqrt(se_block^2 + (x_A - x_B)^2 / 4); the interval is the value +- z of the
level (1.96 at 95 %) times it. How well it covers the truth on plants whose structure differs from the twin's
is measured by ``benchmarks/identify_coverage.py`` (docs/identification.md).

A bias that a missing structure causes alike in both halves neither estimate sees. When several structures are
fitted (``--structure auto``), :func:`model_averaged` widens the chosen one's interval by the others' values,
weighted by how well each explains the data (Buckland et al. 1997).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from statistics import NormalDist

import numpy as np

#: How the recommended interval is made, for the report.
METHOD = (
    "recommended: value +- z se, se = sqrt(se_block^2 + ((x_A - x_B) / 2)^2); se_block the block sandwich "
    "(cluster-robust) covariance over blocks of consecutive windows, x_A and x_B a Gauss-Newton step from "
    "the solution on the first and the second half of each recording"
)


@dataclass(frozen=True)
class Intervals:
    """Standard errors of a window fit by three methods, and the recommended interval.

    Attributes
    ----------
    white : the Jacobian's s^2 (J^T J)^-1 (white residuals assumed; optimistic).
    block : the block sandwich's.
    halves : the two half-recording values (2, P).
    recommended : sqrt(block^2 + ((halves[0] - halves[1]) / 2)^2).
    lower, upper : the recommended interval at ``level``.
    level : its coverage level.
    blocks : the number of blocks of the sandwich.
    block_s : their length, s.
    structures : how many fitted structures ``recommended`` is averaged over (1: this fit's alone;
        :func:`model_averaged`).
    within : this fit's own recommended standard error when ``recommended`` is averaged over structures.
    block_covariance : the block sandwich's covariance (P, P), for the intervals of combinations of the
        parameters (:mod:`pam_axis.twin.identification.combinations`).
    """

    white: np.ndarray
    block: np.ndarray
    halves: np.ndarray
    recommended: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    level: float
    blocks: int
    block_s: float
    structures: int = 1
    within: np.ndarray | None = None
    block_covariance: np.ndarray | None = None

    @property
    def spread(self) -> np.ndarray:
        """``|x_A - x_B| / 2`` of the halves."""
        return 0.5 * np.abs(self.halves[0] - self.halves[1])


def window_blocks(t_start: np.ndarray, source: np.ndarray, block_s: float) -> np.ndarray:
    """Return the block of each window: consecutive windows of one recording, ``block_s`` of start times."""
    # a start on a block's edge belongs to the block it starts (0.6 / 0.2 is 2.9999999999999996)
    keys = np.column_stack([source, np.floor(np.asarray(t_start, float) / block_s + 1e-9)])
    _, index = np.unique(keys, axis=0, return_inverse=True)
    return index.ravel()


def window_halves(t_start: np.ndarray, source: np.ndarray) -> np.ndarray:
    """0 for a window in the first half of its recording's windows (in time), 1 for the second half."""
    out = np.zeros(len(t_start), int)
    for s in np.unique(source):
        idx = np.flatnonzero(source == s)
        order = idx[np.argsort(t_start[idx], kind="stable")]
        out[order[len(order) // 2 :]] = 1
    return out


def _bread(jac: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(J^T J)^-1 by the SVD of J with normalised columns, and the mask of the directions the data see."""
    norms = np.linalg.norm(jac, axis=0)
    scale = np.where(norms > 0.0, norms, 1.0)
    _, sv, vt = np.linalg.svd(jac / scale, full_matrices=False)
    seen = sv > max(sv[0], 1e-300) * 1e-10 if sv.size else sv.astype(bool)
    inv = (vt[seen].T / sv[seen] ** 2) @ vt[seen]
    blind = (np.abs(vt[~seen]).max(axis=0) > 1e-6) if (~seen).any() else np.zeros(len(norms), bool)
    blind |= norms == 0.0
    return inv / np.outer(scale, scale), blind


def block_sandwich(jac: np.ndarray, residuals: np.ndarray, windows: int, blocks: np.ndarray) -> np.ndarray:
    """Cluster-robust covariance B (sum_c g_c g_c^T) B C / (C - 1) (module docstring).

    Parameters
    ----------
    jac : (W n, P) Jacobian of the residuals, window after window.
    residuals : (W n,) residuals at the solution.
    windows : W.
    blocks : (W,) block index of each window.
    """
    p = jac.shape[1]
    bread, blind = _bread(jac)
    per_window = np.einsum("wkp,wk->wp", jac.reshape(windows, -1, p), residuals.reshape(windows, -1))
    count = int(blocks.max()) + 1
    g = np.zeros((count, p))
    np.add.at(g, blocks, per_window)
    meat = g.T @ g * (count / max(count - 1, 1))
    cov = bread @ meat @ bread
    cov[np.ix_(blind, blind)] = np.inf
    return cov


def half_values(
    jac: np.ndarray, residuals: np.ndarray, x: np.ndarray, windows: int, halves: np.ndarray
) -> np.ndarray:
    """(2, P): x - (J_h^T J_h)^-1 J_h^T r_h on each half h (one Gauss-Newton step from the solution)."""
    p = jac.shape[1]
    j3 = jac.reshape(windows, -1, p)
    r2 = residuals.reshape(windows, -1)
    out = np.empty((2, p))
    for h in (0, 1):
        sel = halves == h
        jh = j3[sel].reshape(-1, p)
        bread, blind = _bread(jh)
        step = bread @ (jh.T @ r2[sel].ravel())
        step[blind] = np.nan
        out[h] = x - step
    return out


def intervals(
    jac: np.ndarray,
    residuals: np.ndarray,
    x: np.ndarray,
    white: np.ndarray,
    t_start: np.ndarray,
    source: np.ndarray,
    block_s: float,
    level: float = 0.95,
    bounds: tuple[np.ndarray, np.ndarray] | None = None,
) -> Intervals:
    """All three standard errors and the recommended interval of a window fit (module docstring).

    Parameters
    ----------
    jac, residuals : the Jacobian (W n, P) and the residuals (W n,) at the solution ``x``.
    x : the solution.
    white : the Jacobian's standard errors.
    t_start, source : start time and recording of each window.
    block_s : length of the sandwich's blocks, s.
    level : coverage level of the interval.
    bounds : the fit's (lower, upper): the interval is cut to them (the value cannot lie outside).
    """
    windows = len(t_start)
    blocks = window_blocks(t_start, source, block_s)
    cov = block_sandwich(jac, residuals, windows, blocks)
    block = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    halves = half_values(jac, residuals, x, windows, window_halves(t_start, source))
    spread = 0.5 * np.abs(halves[0] - halves[1])
    recommended = np.sqrt(block**2 + np.where(np.isfinite(spread), spread, np.inf) ** 2)
    z = z_of(level)
    lower, upper = x - z * recommended, x + z * recommended
    if bounds is not None:
        lower, upper = np.maximum(lower, bounds[0]), np.minimum(upper, bounds[1])
    return Intervals(
        white=np.asarray(white, float),
        block=block,
        halves=halves,
        recommended=recommended,
        lower=lower,
        upper=upper,
        level=level,
        blocks=int(blocks.max()) + 1,
        block_s=block_s,
        block_covariance=cov,
    )


def model_averaged(
    fit: Intervals,
    value: np.ndarray,
    others: Sequence[tuple[np.ndarray, np.ndarray]],
    weights: np.ndarray,
    bounds: tuple[np.ndarray, np.ndarray] | None = None,
) -> Intervals:
    """Widen the recommended interval of one structure's fit by the other structures' values.

    The model-averaged standard error of Buckland, Burnham & Augustin (1997) (Burnham & Anderson 2002,
    sec. 4.3.2), about the value this fit reports (the chosen structure's, the one ``identified.toml`` holds):
    se = sum_i w_i sqrt(se_i^2 + (x_i - x)^2) over the structures i (this one among them), w_i their weights
    (:func:`pam_axis.twin.identification.structure.structure_weights`), se_i their recommended standard
    errors. Where the structures disagree about a parameter by more than their own intervals, the interval
    widens to cover the disagreement in proportion to the weights. It is never narrower than this
    structure's own.

    Parameters
    ----------
    fit : this structure's intervals.
    value : this structure's values (P,).
    others : for every structure, this one included in the order of ``weights``: (values, standard errors),
        each (P,) with NaN where that structure does not fit the parameter (it is then left out of the
        average and the weights of the rest renormalised).
    weights : the structures' weights (summing to 1).
    bounds : the fit's (lower, upper): the interval is cut to them.
    """
    se = averaged_standard_error(
        value, np.array([o[0] for o in others], float), np.array([o[1] for o in others], float), weights
    )
    se = np.maximum(se, fit.recommended)  # never narrower than the structure's own interval
    z = z_of(fit.level)
    x = np.asarray(value, float)
    lower, upper = x - z * se, x + z * se
    if bounds is not None:
        lower, upper = np.maximum(lower, bounds[0]), np.minimum(upper, bounds[1])
    return replace(
        fit, recommended=se, lower=lower, upper=upper, structures=len(others), within=fit.recommended
    )


def averaged_standard_error(
    value: np.ndarray, values: np.ndarray, errors: np.ndarray, weights: np.ndarray
) -> np.ndarray:
    """Return sum_i w_i sqrt(se_i^2 + (x_i - x)^2) over the structures i (:func:`model_averaged`).

    Parameters
    ----------
    value : the chosen structure's values x (P,).
    values, errors : every structure's values x_i and standard errors se_i (S, P), NaN where a structure
        does not have the quantity (left out, the weights of the rest renormalised).
    weights : the structures' weights (S,).
    """
    x = np.asarray(value, float)
    vals = np.asarray(values, float)
    ses = np.asarray(errors, float)
    w = np.asarray(weights, float)[:, None] * np.isfinite(vals)
    w = w / np.where(w.sum(axis=0) > 0.0, w.sum(axis=0), 1.0)
    terms = np.sqrt(np.where(np.isfinite(vals), ses, 0.0) ** 2 + np.nan_to_num(vals - x) ** 2)
    with np.errstate(invalid="ignore"):
        return np.where(w > 0.0, w * terms, 0.0).sum(axis=0)


def z_of(level: float) -> float:
    """Return the normal quantile of a two-sided ``level`` (1.96 at 0.95)."""
    if not 0.0 < level < 1.0:
        raise ValueError(f"level = {level!r} must lie in (0, 1)")
    return NormalDist().inv_cdf(0.5 + 0.5 * level)


__all__ = [
    "METHOD",
    "Intervals",
    "averaged_standard_error",
    "block_sandwich",
    "half_values",
    "intervals",
    "model_averaged",
    "window_blocks",
    "window_halves",
    "z_of",
]
