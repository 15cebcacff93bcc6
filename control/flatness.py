"""Flatness-based inverse of the control model, eq. (24)-(29).

The flat outputs are y1 = phi and y2 = p_M = (p_l + p_r) / 2. From y1 and its derivatives up to the third and
from y2 and its rate, the torque balance of eq. (1) with the observer's disturbance estimate,

    J(phi) phi_dd + k(phi, phi_dot) + tau_U = tau(phi, p_l, p_r) = c_l(phi) p_l + c_r(phi) p_r + tau_0(phi),

(the force map eq. 7 is affine in pressure, so tau is affine in p_l, p_r) together with p_l + p_r = 2 p_M
gives the desired pressures p_ld, p_rd; its time derivative (tau_U held constant) with p_l_dot + p_r_dot = 2
p_M_dot gives the desired pressure rates; eq. (6), affine in u, then gives the desired inputs u_d = [u_ld,
u_rd].

:func:`flat_point` is the compiled kernel for one instant (the NMPC calls it once per sample for the end of
the horizon); :func:`flat_inverse` is the vectorised Python-facing version over a sampled reference.
"""

from __future__ import annotations

from collections.abc import Mapping

import numba
import numpy as np

from pam_axis.control.model import LEFT, RIGHT, drive_torque, mechanics_terms, muscle_geometry, pressure_terms
from pam_axis.errors import InputError

#: Column order of a reference grid as used by the controller: y1 and its derivatives, y2 and its rate.
REF_COLUMNS = ("phi", "phi_dot", "phi_ddot", "phi_dddot", "p_mean", "p_mean_dot")


@numba.njit(cache=True)
def flat_point(
    th: np.ndarray, phi: float, w: float, acc: float, jerk: float, pm: float, pm_dot: float, tau_u: float
) -> tuple[float, float, float, float, float, float]:
    """Desired state and input at one instant from the flat outputs.

    Returns
    -------
    tuple[float, float, float, float, float, float]
        (phi_d, phi_dot_d, p_ld, p_rd, u_ld, u_rd) in rad, rad/s, Pa, Pa, Pa m^3/s, Pa m^3/s.
    """
    jj, djj, k, dk_dphi, dk_dw = mechanics_terms(th, phi, w)
    tau_req = jj * acc + k + tau_u
    tau_req_dot = djj * w * acc + jj * jerk + dk_dphi * w + dk_dw * acc
    tau0, _, c_l, c_r = drive_torque(th, phi, 0.0, 0.0)
    den = c_l - c_r
    pl = (tau_req - tau0 - 2.0 * pm * c_r) / den
    pr = 2.0 * pm - pl
    _, dtau_dphi, _, _ = drive_torque(th, phi, pl, pr)
    pl_dot = (tau_req_dot - dtau_dphi * w - 2.0 * pm_dot * c_r) / den
    pr_dot = 2.0 * pm_dot - pl_dot
    dll, dll1, dll2 = muscle_geometry(th, phi, LEFT)
    dlr, dlr1, dlr2 = muscle_geometry(th, phi, RIGHT)
    fl0, _, _, _, gl = pressure_terms(th, dll, dll1, dll2, w, pl, 0.0)
    fr0, _, _, _, gr = pressure_terms(th, dlr, dlr1, dlr2, w, pr, 0.0)
    return phi, w, pl, pr, (pl_dot - fl0) / gl, (pr_dot - fr0) / gr


@numba.njit(cache=True)
def flat_grid(th: np.ndarray, grid: np.ndarray, tau_u: float, xd: np.ndarray, ud: np.ndarray) -> None:
    """:func:`flat_point` per row of ``grid`` (:data:`REF_COLUMNS`) into ``xd`` (N, 4), ``ud`` (N, 2)."""
    for i in range(grid.shape[0]):
        r = flat_point(th, grid[i, 0], grid[i, 1], grid[i, 2], grid[i, 3], grid[i, 4], grid[i, 5], tau_u)
        xd[i, 0], xd[i, 1], xd[i, 2], xd[i, 3] = r[0], r[1], r[2], r[3]
        ud[i, 0], ud[i, 1] = r[4], r[5]


def reference_grid(samples: Mapping[str, np.ndarray]) -> np.ndarray:
    """Stack sampled reference fields (``Reference.sample``) into an (N, 6) grid (:data:`REF_COLUMNS`)."""
    missing = [c for c in REF_COLUMNS if c not in samples]
    if missing:
        raise InputError(f"reference samples lack the fields {missing}")
    grid = np.column_stack([np.asarray(samples[c], dtype=float) for c in REF_COLUMNS])
    if not np.all(np.isfinite(grid)):
        raise InputError("reference samples contain non-finite values")
    return np.ascontiguousarray(grid)


def flat_inverse(
    theta: np.ndarray, samples: Mapping[str, np.ndarray], tau_u: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Desired states x_d (N, 4) and inputs u_d (N, 2) along a sampled reference (vectorised eq. 24-29).

    Parameters
    ----------
    theta : numpy.ndarray
        Packed model parameters (``theta`` of :class:`pam_axis.control.model.NominalModel`).
    samples : Mapping[str, numpy.ndarray]
        Arrays ``phi, phi_dot, phi_ddot, phi_dddot, p_mean, p_mean_dot`` of equal length.
    tau_u : float, optional
        Disturbance torque included in the torque balance, N m.
    """
    grid = reference_grid(samples)
    xd = np.empty((grid.shape[0], 4))
    ud = np.empty((grid.shape[0], 2))
    flat_grid(theta, grid, float(tau_u), xd, ud)
    return xd, ud
