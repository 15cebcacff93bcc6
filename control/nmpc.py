"""The NMPC of section III: minimise the predicted error at the horizon's end by one Newton step per sample.

Per sample k (eq. 10-19, 23):

1. predict with the Euler control model over the horizon from the measured state x_k with the input sequence
   u_{k,M} (the observer's disturbance torque tau_U held constant over the horizon), projecting every input
   onto what the nominal valve can deliver at the predicted pressure (see *Constraints*);
2. the end-point error e_M = W (x_{k+M} - x_d(t_k + T_P)) with the per-state weights W (see *Scaling*);
3. the horizon Jacobian dx_{k+M}/du_{k,M} by the backward chain rule of eq. (23) with the exact A_i, B_i of
   the Euler map (:func:`pam_axis.control.model.stage_jacobian`; the prediction of step 1 evaluates them with
   the step, one model evaluation per stage, and the chain skips their structural zeros) - or, for
   comparison, A_i, B_i by finite differences of the Euler map (the paper's numerical variant,
   ``jac_mode = JAC_FD``);
4. the minimum-norm Newton step du = -J^+ e = -J^T S^-1 e with S = J J^T (4x4) by Cholesky. When S is badly
   conditioned - a pivot <= 0, or (max L_ii / min L_ii)^2 > ``cond_max`` (L_ii the Cholesky diagonal, a cheap
   lower bound of the condition number of S) - the step is solved, as the paper advises for badly conditioned
   problems, by the QR factorisation J^T = Q R (Householder) and the SVD of the 4x4 R = U Sigma V^T:
   du = -Q U Sigma^+ V^T e, singular values below 1e-13 sigma_max dropped (counted in
   ``info[INFO_FALLBACK]``).
   QR works on J itself, so its accuracy depends on cond(J), not cond(S) = cond(J)^2, and it gives the exact
   minimum-norm step whatever the error weights are: unlike a damping lambda I it adds no bias that depends
   on the scale of the weights;
5. the step width by the Armijo rule: eta = 1, 1/2, ... (at most ``max_halvings`` halvings), accepted when
   ``0.5 |e(u + eta du)|^2 <= (1 - 2 sigma eta) 0.5 |e(u)|^2`` (Gauss-Newton descent rate);
6. apply the first element (eq. 19), shift by one sample and append u_d at the end (eq. 18).

Scaling. The inputs u = R_L T_0 mdot are of order 1e3 Pa m^3/s; the Newton step is computed in scaled
inputs u / ``u_scale`` (default 1000 Pa m^3/s for both inputs, i.e. order one). A uniform input scale changes
neither the step nor cond(S). The end-point error is weighted per state by ``weights`` = 1 / (1 mrad,
10 mrad/s, 0.1 bar, 0.1 bar) by default; the minimum-norm step is invariant to that diagonal weighting, so
it only shapes the Armijo test - and the conditioning of S: with these weights cond(S) stays at about 10,
with unweighted SI errors it reaches about 1e13, where the QR/SVD solve takes over.

Constraints. Inputs are constrained by PROJECTION, not by a penalty: inside every prediction (initial and each
line-search candidate) u_i is clipped to [u_min(p_i), u_max(p_i)], the mass flow of the fully venting / fully
filling nominal valve at the predicted pressure. Inputs held at a bound that the Newton step would push
further out are removed from the step (their Jacobian columns are zeroed and the step is recomputed once), so
the remaining inputs take over the correction.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from pam_axis.control.flatness import flat_point
from pam_axis.control.model import euler_step_jac, input_bounds, rhs_terms, stage_jacobian
from pam_axis.packed import Layout

JAC_EXACT = 0
JAC_FD = 1

#: The statistics a step writes into its info vector.
INFO = Layout(
    (
        ("cost0", 1),  # weighted end-point cost before the step
        ("cost1", 1),  # after the step
        ("eta", 1),  # accepted step width (0 when no candidate improved)
        ("halvings", 1),  # halvings of the last line search
        ("fallbacks", 1),  # number of QR/SVD (fallback) solves in this step
        ("active", 1),  # inputs removed from the step because they sit at a bound
        ("cond", 1),  # (max L_ii / min L_ii)^2 of the last factorisation
    )
)
INFO_COST0 = INFO.offset["cost0"]
INFO_COST1 = INFO.offset["cost1"]
INFO_ETA = INFO.offset["eta"]
INFO_HALVINGS = INFO.offset["halvings"]
INFO_FALLBACK = INFO.offset["fallbacks"]
INFO_ACTIVE = INFO.offset["active"]
INFO_COND = INFO.offset["cond"]
INFO_SIZE = INFO.size


@numba.njit(cache=True)
def predict(
    th: np.ndarray,
    ts: float,
    x0: np.ndarray,
    tau_u: float,
    u: np.ndarray,
    x: np.ndarray,
    u_out: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    project: bool,
) -> None:
    """Predict x (M+1, 4) from x0 with inputs u (M, 2); projected inputs into u_out, bounds into lo/hi."""
    m = u.shape[0]
    x[0, 0], x[0, 1], x[0, 2], x[0, 3] = x0[0], x0[1], x0[2], x0[3]
    for i in range(m):
        ul, ur = u[i, 0], u[i, 1]
        if project:
            lol, hil = input_bounds(th, x[i, 2])
            lor, hir = input_bounds(th, x[i, 3])
            lo[i, 0], hi[i, 0], lo[i, 1], hi[i, 1] = lol, hil, lor, hir
            ul = min(max(ul, lol), hil)
            ur = min(max(ur, lor), hir)
        u_out[i, 0], u_out[i, 1] = ul, ur
        f0, f1, f2, f3 = rhs_terms(th, x[i, 0], x[i, 1], x[i, 2], x[i, 3], ul, ur, tau_u)
        x[i + 1, 0] = x[i, 0] + ts * f0
        x[i + 1, 1] = x[i, 1] + ts * f1
        x[i + 1, 2] = x[i, 2] + ts * f2
        x[i + 1, 3] = x[i, 3] + ts * f3


#: Free entries of one stage's Jacobians kept per stage (:func:`pam_axis.control.model.stage_jacobian`):
#: A_10, A_11, A_12, A_13, A_20, A_21, A_22, A_30, A_31, A_33, B_20, B_31.
STAGE_JAC_SIZE = 12


@numba.njit(cache=True)
def predict_jac(
    th: np.ndarray,
    ts: float,
    x0: np.ndarray,
    tau_u: float,
    u: np.ndarray,
    x: np.ndarray,
    u_out: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    project: bool,
    ab: np.ndarray,
) -> None:
    """:func:`predict` that also keeps each stage's exact Jacobians at (x_i, projected u_i) in ``ab`` (M, 12).

    One evaluation of the model per stage gives both the step and its Jacobians (the same numbers as a
    prediction followed by :func:`stage_jacobians`).
    """
    m = u.shape[0]
    x[0, 0], x[0, 1], x[0, 2], x[0, 3] = x0[0], x0[1], x0[2], x0[3]
    for i in range(m):
        ul, ur = u[i, 0], u[i, 1]
        if project:
            lol, hil = input_bounds(th, x[i, 2])
            lor, hir = input_bounds(th, x[i, 3])
            lo[i, 0], hi[i, 0], lo[i, 1], hi[i, 1] = lol, hil, lor, hir
            ul = min(max(ul, lol), hil)
            ur = min(max(ur, lor), hir)
        u_out[i, 0], u_out[i, 1] = ul, ur
        r = stage_jacobian(th, x[i, 0], x[i, 1], x[i, 2], x[i, 3], ul, ur, tau_u, ts)
        x[i + 1, 0], x[i + 1, 1], x[i + 1, 2], x[i + 1, 3] = r[0], r[1], r[2], r[3]
        for j in range(STAGE_JAC_SIZE):
            ab[i, j] = r[4 + j]


@numba.njit(cache=True)
def stage_jacobians(
    th: np.ndarray, ts: float, x: np.ndarray, u: np.ndarray, tau_u: float, ab: np.ndarray
) -> None:
    """Write the exact Jacobians of every stage at (x_i, u_i) into ``ab`` (M, 12), :data:`STAGE_JAC_SIZE`."""
    for i in range(u.shape[0]):
        r = stage_jacobian(th, x[i, 0], x[i, 1], x[i, 2], x[i, 3], u[i, 0], u[i, 1], tau_u, ts)
        for j in range(STAGE_JAC_SIZE):
            ab[i, j] = r[4 + j]


@numba.njit(cache=True)
def end_cost(x: np.ndarray, xd: np.ndarray, weights: np.ndarray, e: np.ndarray) -> float:
    """Weighted end-point error e = W (x_M - x_d) into ``e``; returns ``0.5 |e|^2``."""
    m = x.shape[0] - 1
    c = 0.0
    for j in range(4):
        e[j] = weights[j] * (x[m, j] - xd[j])
        c += e[j] * e[j]
    return 0.5 * c


@numba.njit(cache=True)
def step_jacobians_fd(
    th: np.ndarray, x: np.ndarray, u: np.ndarray, tau_u: float, ts: float, a: np.ndarray, b: np.ndarray
) -> None:
    """A_i, B_i of the Euler map by forward differences of f (the paper's numerical approach), no allocation.

    A = I + t_s (f(x + h_j e_j, u) - f(x, u)) / h_j, B = t_s (f(x, u + h_u e_j) - f(x, u)) / h_u with steps
    h = (1e-7 rad, 1e-6 rad/s, 0.1 Pa, 0.1 Pa) and h_u = 1e-3 Pa m^3/s.
    """
    phi, w, pl, pr, ul, ur = x[0], x[1], x[2], x[3], u[0], u[1]
    f0 = rhs_terms(th, phi, w, pl, pr, ul, ur, tau_u)
    hx = (1e-7, 1e-6, 1e-1, 1e-1)
    hu = 1e-3
    for j in range(4):
        h = hx[j]
        if j == 0:
            f1 = rhs_terms(th, phi + h, w, pl, pr, ul, ur, tau_u)
        elif j == 1:
            f1 = rhs_terms(th, phi, w + h, pl, pr, ul, ur, tau_u)
        elif j == 2:
            f1 = rhs_terms(th, phi, w, pl + h, pr, ul, ur, tau_u)
        else:
            f1 = rhs_terms(th, phi, w, pl, pr + h, ul, ur, tau_u)
        for i in range(4):
            a[i, j] = (1.0 if i == j else 0.0) + ts * (f1[i] - f0[i]) / h
    for j in range(2):
        if j == 0:
            f1 = rhs_terms(th, phi, w, pl, pr, ul + hu, ur, tau_u)
        else:
            f1 = rhs_terms(th, phi, w, pl, pr, ul, ur + hu, tau_u)
        for i in range(4):
            b[i, j] = ts * (f1[i] - f0[i]) / hu


@numba.njit(cache=True)
def _horizon_jacobian_dense(
    th: np.ndarray,
    ts: float,
    x: np.ndarray,
    u: np.ndarray,
    tau_u: float,
    weights: np.ndarray,
    u_scale: np.ndarray,
    jac: np.ndarray,
    jac_mode: int,
) -> None:
    """:func:`horizon_jacobian` with full 4x4 and 4x2 products (any A_i, B_i, non-finite ones too)."""
    m = u.shape[0]
    p = np.zeros((4, 4))
    q = np.empty((4, 4))
    a = np.empty((4, 4))
    b = np.empty((4, 2))
    out = np.empty(4)
    for j in range(4):
        p[j, j] = weights[j]
    for i in range(m - 1, -1, -1):
        if jac_mode == JAC_FD:
            step_jacobians_fd(th, x[i], u[i], tau_u, ts, a, b)
        else:
            euler_step_jac(th, x[i], u[i], tau_u, ts, out, a, b)
        for r in range(4):
            s0 = 0.0
            s1 = 0.0
            for c in range(4):
                s0 += p[r, c] * b[c, 0]
                s1 += p[r, c] * b[c, 1]
            jac[r, 2 * i] = s0 * u_scale[0]
            jac[r, 2 * i + 1] = s1 * u_scale[1]
        for r in range(4):
            for c in range(4):
                s = 0.0
                for k in range(4):
                    s += p[r, k] * a[k, c]
                q[r, c] = s
        for r in range(4):
            for c in range(4):
                p[r, c] = q[r, c]


@numba.njit(cache=True)
def chain_jacobian(
    ab: np.ndarray, ts: float, weights: np.ndarray, u_scale: np.ndarray, jac: np.ndarray
) -> bool:
    """W dx_M/du_{k,M} diag(u_scale) into ``jac`` (4, 2M) by eq. (23) from the stage Jacobians ``ab``.

    P = W A_{M-1} ... A_{i+1} is carried backwards; column block i of J is P B_i. The products skip the
    entries of A_i and B_i that are zero by structure (:func:`pam_axis.control.model.stage_jacobian`) and
    keep the order of the remaining terms, so for finite P they give the same bits as the full products
    (a sum started at +0 is never -0, so leaving out its +-0 terms changes nothing). Returns False when a
    P is not finite: the full products (``_horizon_jacobian_dense``) must be used then, since a skipped
    inf * 0 would have been NaN.
    """
    m = ab.shape[0]
    us0, us1 = u_scale[0], u_scale[1]
    p00, p01, p02, p03 = weights[0], 0.0, 0.0, 0.0
    p10, p11, p12, p13 = 0.0, weights[1], 0.0, 0.0
    p20, p21, p22, p23 = 0.0, 0.0, weights[2], 0.0
    p30, p31, p32, p33 = 0.0, 0.0, 0.0, weights[3]
    chk = (p00 + p11 + p22 + p33) * 0.0  # NaN once any P is not finite (or its sum overflows)
    for i in range(m - 1, -1, -1):
        a10, a11, a12, a13 = ab[i, 0], ab[i, 1], ab[i, 2], ab[i, 3]
        a20, a21, a22 = ab[i, 4], ab[i, 5], ab[i, 6]
        a30, a31, a33 = ab[i, 7], ab[i, 8], ab[i, 9]
        b20, b31 = ab[i, 10], ab[i, 11]
        jac[0, 2 * i] = (0.0 + p02 * b20) * us0
        jac[1, 2 * i] = (0.0 + p12 * b20) * us0
        jac[2, 2 * i] = (0.0 + p22 * b20) * us0
        jac[3, 2 * i] = (0.0 + p32 * b20) * us0
        jac[0, 2 * i + 1] = (0.0 + p03 * b31) * us1
        jac[1, 2 * i + 1] = (0.0 + p13 * b31) * us1
        jac[2, 2 * i + 1] = (0.0 + p23 * b31) * us1
        jac[3, 2 * i + 1] = (0.0 + p33 * b31) * us1
        if i == 0:
            break  # P A_0 is not needed
        # P <- P A_i with A_i row 0 = [1, t_s, 0, 0], A_23 = A_32 = 0
        q00 = ((0.0 + p00) + p01 * a10) + p02 * a20 + p03 * a30
        q01 = ((0.0 + p00 * ts) + p01 * a11) + p02 * a21 + p03 * a31
        q02 = (0.0 + p01 * a12) + p02 * a22
        q03 = (0.0 + p01 * a13) + p03 * a33
        q10 = ((0.0 + p10) + p11 * a10) + p12 * a20 + p13 * a30
        q11 = ((0.0 + p10 * ts) + p11 * a11) + p12 * a21 + p13 * a31
        q12 = (0.0 + p11 * a12) + p12 * a22
        q13 = (0.0 + p11 * a13) + p13 * a33
        q20 = ((0.0 + p20) + p21 * a10) + p22 * a20 + p23 * a30
        q21 = ((0.0 + p20 * ts) + p21 * a11) + p22 * a21 + p23 * a31
        q22 = (0.0 + p21 * a12) + p22 * a22
        q23 = (0.0 + p21 * a13) + p23 * a33
        q30 = ((0.0 + p30) + p31 * a10) + p32 * a20 + p33 * a30
        q31 = ((0.0 + p30 * ts) + p31 * a11) + p32 * a21 + p33 * a31
        q32 = (0.0 + p31 * a12) + p32 * a22
        q33 = (0.0 + p31 * a13) + p33 * a33
        p00, p01, p02, p03 = q00, q01, q02, q03
        p10, p11, p12, p13 = q10, q11, q12, q13
        p20, p21, p22, p23 = q20, q21, q22, q23
        p30, p31, p32, p33 = q30, q31, q32, q33
        chk += (
            (p00 + p01 + p02 + p03)
            + (p10 + p11 + p12 + p13)
            + (p20 + p21 + p22 + p23)
            + (p30 + p31 + p32 + p33)
        ) * 0.0
    return chk == 0.0


@numba.njit(cache=True)
def horizon_jacobian(
    th: np.ndarray,
    ts: float,
    x: np.ndarray,
    u: np.ndarray,
    tau_u: float,
    weights: np.ndarray,
    u_scale: np.ndarray,
    jac: np.ndarray,
    jac_mode: int,
) -> None:
    """W dx_M/du_{k,M} diag(u_scale) into ``jac`` (4, 2M) by the backward chain rule of eq. (23)."""
    if jac_mode == JAC_EXACT:
        ab = np.empty((u.shape[0], STAGE_JAC_SIZE))
        stage_jacobians(th, ts, x, u, tau_u, ab)
        if chain_jacobian(ab, ts, weights, u_scale, jac):
            return
    _horizon_jacobian_dense(th, ts, x, u, tau_u, weights, u_scale, jac, jac_mode)


@numba.njit(cache=True)
def _cholesky4(s: np.ndarray, el: np.ndarray) -> bool:
    """Cholesky factor of the 4x4 SPD matrix s into el (lower); False when a pivot is not positive."""
    for j in range(4):
        d = s[j, j]
        for k in range(j):
            d -= el[j, k] * el[j, k]
        if not d > 0.0:
            return False
        el[j, j] = np.sqrt(d)
        for i in range(j + 1, 4):
            v = s[i, j]
            for k in range(j):
                v -= el[i, k] * el[j, k]
            el[i, j] = v / el[j, j]
        for i in range(j):
            el[i, j] = 0.0
    return True


@numba.njit(cache=True)
def qr_svd_step(jac: np.ndarray, e: np.ndarray, du: np.ndarray, rcond: float = 1e-13) -> None:
    """Du = -J^+ e by Householder QR of J^T (2M x 4) and the SVD of its 4x4 triangle (scale-free fallback).

    J^T = Q R, R = U Sigma V^T, so J = V Sigma U^T Q^T and J^+ = Q U Sigma^+ V^T; singular values below
    ``rcond`` sigma_max are dropped (rank-deficient J: the minimum-norm least-squares step).
    """
    n2 = jac.shape[1]
    a = np.empty((n2, 4))
    for k in range(n2):
        for j in range(4):
            a[k, j] = jac[j, k]
    vs = np.zeros((4, n2))
    beta = np.zeros(4)
    for j in range(4):
        norm = 0.0
        for k in range(j, n2):
            norm += a[k, j] * a[k, j]
        norm = np.sqrt(norm)
        if norm == 0.0:
            continue
        alpha = -norm if a[j, j] >= 0.0 else norm
        for k in range(j, n2):
            vs[j, k] = a[k, j]
        vs[j, j] -= alpha
        vnorm2 = 0.0
        for k in range(j, n2):
            vnorm2 += vs[j, k] * vs[j, k]
        if vnorm2 == 0.0:
            continue
        beta[j] = 2.0 / vnorm2
        for c in range(j, 4):
            dot = 0.0
            for k in range(j, n2):
                dot += vs[j, k] * a[k, c]
            dot *= beta[j]
            for k in range(j, n2):
                a[k, c] -= dot * vs[j, k]
    r = np.zeros((4, 4))
    for i in range(4):
        for j in range(i, 4):
            r[i, j] = a[i, j]
            if not np.isfinite(a[i, j]):
                for k in range(n2):
                    du[k] = np.nan  # a non-finite Jacobian: the caller restarts the sequence
                return
    uu, sig, vt = np.linalg.svd(r)
    tol = rcond * sig[0]
    t = np.zeros(4)
    for i in range(4):
        acc = 0.0
        for j in range(4):
            acc += vt[i, j] * e[j]
        t[i] = acc / sig[i] if sig[i] > tol else 0.0
    y = np.zeros(n2)
    for i in range(4):
        acc = 0.0
        for j in range(4):
            acc += uu[i, j] * t[j]
        y[i] = acc
    for j in range(3, -1, -1):  # y <- H_j y, Q = H_0 H_1 H_2 H_3
        if beta[j] == 0.0:
            continue
        dot = 0.0
        for k in range(j, n2):
            dot += vs[j, k] * y[k]
        dot *= beta[j]
        for k in range(j, n2):
            y[k] -= dot * vs[j, k]
    for k in range(n2):
        du[k] = -y[k]


@numba.njit(cache=True)
def min_norm_step(jac: np.ndarray, e: np.ndarray, du: np.ndarray, cond_max: float) -> tuple[bool, float]:
    """Solve du = -J^T (J J^T)^-1 e (flat, scaled inputs); return (fallback used, Cholesky condition)."""
    n2 = jac.shape[1]
    s = np.zeros((4, 4))
    el = np.zeros((4, 4))
    for r in range(4):
        for c in range(r + 1):
            acc = 0.0
            for k in range(n2):
                acc += jac[r, k] * jac[c, k]
            s[r, c] = acc
            s[c, r] = acc
    ok = _cholesky4(s, el)
    cond = np.inf
    if ok:
        dmax = max(el[0, 0], el[1, 1], el[2, 2], el[3, 3])
        dmin = min(el[0, 0], el[1, 1], el[2, 2], el[3, 3])
        cond = (dmax / dmin) ** 2
    fallback = (not ok) or cond > cond_max
    if fallback:
        qr_svd_step(jac, e, du)
        return True, cond
    y = np.empty(4)
    for i in range(4):  # forward: L y = e
        v = e[i]
        for k in range(i):
            v -= el[i, k] * y[k]
        y[i] = v / el[i, i]
    for i in range(3, -1, -1):  # backward: L^T y = y
        v = y[i]
        for k in range(i + 1, 4):
            v -= el[k, i] * y[k]
        y[i] = v / el[i, i]
    for k in range(n2):
        du[k] = -(jac[0, k] * y[0] + jac[1, k] * y[1] + jac[2, k] * y[2] + jac[3, k] * y[3])
    return fallback, cond


class NmpcOptions(NamedTuple):
    """The NMPC's fixed settings, built once per controller.

    They are passed to :func:`nmpc_iterate`, :func:`nmpc_track_step` and :func:`line_search` as one
    argument. The compiled kernels unpack it by position, so the plain tuple of its fields
    (``tuple(options)``) is accepted too, and is what a caller passes once per sample: numba types a plain
    tuple argument on its fast path, a named tuple through Python (about a microsecond a call).

    Attributes
    ----------
    ts : float
        Sample time t_s, s.
    weights : numpy.ndarray
        Per-state weights of the end-point error e_M (4,), the inverse error scales.
    u_scale : numpy.ndarray
        Input scaling (2,), Pa m^3/s.
    iterations : int
        Newton iterations per sample.
    max_halvings : int
        Armijo halvings of eta from 1.
    sigma : float
        Sufficient-decrease constant of the Armijo test.
    cond_max : float
        Bound on the Cholesky condition estimate beyond which the damped fallback is used.
    project : bool
        Project the inputs onto what the nominal valve can deliver.
    jac_mode : int
        ``JAC_EXACT`` or ``JAC_FD``.
    """

    ts: float
    weights: np.ndarray
    u_scale: np.ndarray
    iterations: int
    max_halvings: int
    sigma: float
    cond_max: float
    project: bool
    jac_mode: int


class LineSearchWork(NamedTuple):
    """Scratch arrays of :func:`line_search` (M the horizon), passed as one argument (or its plain tuple).

    Attributes
    ----------
    cand : numpy.ndarray
        Candidate input sequence (M, 2).
    v : numpy.ndarray
        The accepted candidate after projection (M, 2), on return.
    xc : numpy.ndarray
        Its prediction (M+1, 4), on return.
    lo, hi : numpy.ndarray
        Input bounds along the prediction (M, 2).
    e : numpy.ndarray
        Weighted end-point error (4,).
    """

    cand: np.ndarray
    v: np.ndarray
    xc: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    e: np.ndarray


@numba.njit(cache=True)
def line_search(
    th: np.ndarray,
    opts: NmpcOptions,
    x0: np.ndarray,
    tau_u: float,
    u: np.ndarray,
    du: np.ndarray,
    xd: np.ndarray,
    cost0: float,
    scratch: LineSearchWork,
) -> tuple[float, float, int]:
    """Armijo halving from eta = 1; the accepted inputs and prediction are left in ``scratch.v``, ``.xc``.

    ``opts`` are the NMPC's settings (:class:`NmpcOptions` or its plain tuple: t_s, the weights, the input
    scale, the halvings, sigma and the projection are read), ``scratch`` the arrays of
    :class:`LineSearchWork` (or their plain tuple).

    Returns (eta, cost, halvings); eta = 0 (v = u, cost = cost0) when no candidate decreased the cost.
    """
    ts, weights, u_scale, _iterations, max_halvings, sigma, _cond_max, project, _jac_mode = opts
    cand, v, xc, lo, hi, e = scratch
    m = u.shape[0]
    eta = 1.0
    best_eta = 0.0
    best_cost = cost0
    halvings = 0
    for h in range(max_halvings + 1):
        halvings = h
        for i in range(m):
            cand[i, 0] = u[i, 0] + eta * du[2 * i] * u_scale[0]
            cand[i, 1] = u[i, 1] + eta * du[2 * i + 1] * u_scale[1]
        predict(th, ts, x0, tau_u, cand, xc, v, lo, hi, project)
        c = end_cost(xc, xd, weights, e)
        if c <= (1.0 - 2.0 * sigma * eta) * cost0:
            return eta, c, h
        if c < best_cost:
            best_cost = c
            best_eta = eta
        eta *= 0.5
    eta = best_eta
    for i in range(m):
        cand[i, 0] = u[i, 0] + eta * du[2 * i] * u_scale[0]
        cand[i, 1] = u[i, 1] + eta * du[2 * i + 1] * u_scale[1]
    predict(th, ts, x0, tau_u, cand, xc, v, lo, hi, project)
    return eta, end_cost(xc, xd, weights, e), halvings


@numba.njit(cache=True)
def _free_active(u: np.ndarray, lo: np.ndarray, hi: np.ndarray, du: np.ndarray, jac: np.ndarray) -> int:
    """Zero the Jacobian columns of inputs at a bound that du pushes outwards; returns how many."""
    m = u.shape[0]
    n = 0
    for i in range(m):
        for c in range(2):
            k = 2 * i + c
            tol = 1e-9 * (hi[i, c] - lo[i, c])
            if (u[i, c] <= lo[i, c] + tol and du[k] < 0.0) or (u[i, c] >= hi[i, c] - tol and du[k] > 0.0):
                for r in range(4):
                    jac[r, k] = 0.0
                n += 1
    return n


@numba.njit(cache=True)
def nmpc_iterate(
    th: np.ndarray,
    opts: NmpcOptions,
    x0: np.ndarray,
    tau_u: float,
    u: np.ndarray,
    xd: np.ndarray,
    work: np.ndarray,
    info: np.ndarray,
) -> None:
    """Newton iterations (eq. 17) on the input sequence ``u`` (M, 2) in place; statistics into ``info``.

    ``opts`` are the fixed settings (:class:`NmpcOptions` or its plain tuple); ``work`` is a float64
    scratch array of :func:`work_size` (M) elements (no allocation per sample beyond the small kernels'
    locals).
    """
    ts, weights, u_scale, iterations, _max_halvings, _sigma, cond_max, project, jac_mode = opts
    m = u.shape[0]
    # Carve the scratch buffer (no allocation per step beyond the small kernels' locals).
    o = 0
    x = work[o : o + (m + 1) * 4].reshape((m + 1, 4))
    o += (m + 1) * 4
    xc = work[o : o + (m + 1) * 4].reshape((m + 1, 4))
    o += (m + 1) * 4
    v = work[o : o + m * 2].reshape((m, 2))
    o += m * 2
    cand = work[o : o + m * 2].reshape((m, 2))
    o += m * 2
    lo = work[o : o + m * 2].reshape((m, 2))
    o += m * 2
    hi = work[o : o + m * 2].reshape((m, 2))
    o += m * 2
    du = work[o : o + m * 2]
    o += m * 2
    jac = work[o : o + 8 * m].reshape((4, 2 * m))
    o += 8 * m
    ab = work[o : o + STAGE_JAC_SIZE * m].reshape((m, STAGE_JAC_SIZE))
    o += STAGE_JAC_SIZE * m
    e = work[o : o + 4]
    exact = jac_mode == JAC_EXACT
    if exact:
        predict_jac(th, ts, x0, tau_u, u, x, v, lo, hi, project, ab)  # the first iteration's Jacobians too
    else:
        predict(th, ts, x0, tau_u, u, x, v, lo, hi, project)
    for i in range(m):
        u[i, 0], u[i, 1] = v[i, 0], v[i, 1]
    cost = end_cost(x, xd, weights, e)
    info[INFO_COST0] = cost
    info[INFO_FALLBACK] = 0.0
    info[INFO_ACTIVE] = 0.0
    info[INFO_ETA] = 0.0
    info[INFO_HALVINGS] = 0.0
    info[INFO_COND] = 0.0
    for it in range(iterations):
        if exact:
            if it > 0:
                stage_jacobians(th, ts, x, u, tau_u, ab)
            if not chain_jacobian(ab, ts, weights, u_scale, jac):
                _horizon_jacobian_dense(th, ts, x, u, tau_u, weights, u_scale, jac, jac_mode)
        else:
            _horizon_jacobian_dense(th, ts, x, u, tau_u, weights, u_scale, jac, jac_mode)
        fb, cond = min_norm_step(jac, e, du, cond_max)
        info[INFO_FALLBACK] += 1.0 if fb else 0.0
        if project:
            n_act = _free_active(u, lo, hi, du, jac)
            if n_act > 0:
                fb, cond = min_norm_step(jac, e, du, cond_max)
                info[INFO_FALLBACK] += 1.0 if fb else 0.0
            info[INFO_ACTIVE] = n_act
        info[INFO_COND] = cond
        eta, cost_new, halv = line_search(th, opts, x0, tau_u, u, du, xd, cost, (cand, v, xc, lo, hi, e))
        info[INFO_ETA] = eta
        info[INFO_HALVINGS] = halv
        for i in range(m):
            u[i, 0], u[i, 1] = v[i, 0], v[i, 1]
        for i in range(m + 1):
            for j in range(4):
                x[i, j] = xc[i, j]
        cost = cost_new
        end_cost(x, xd, weights, e)
    info[INFO_COST1] = cost


def work_size(horizon: int) -> int:
    """Length of the scratch buffer :func:`nmpc_iterate` needs for a horizon of M samples."""
    m = int(horizon)
    # x, xc; v, cand, lo, hi, du; J; the stage Jacobians; e; and the end point x_d of nmpc_track_step
    return 2 * (m + 1) * 4 + 5 * m * 2 + 8 * m + STAGE_JAC_SIZE * m + 4 + 4


@numba.njit(cache=True)
def nmpc_track_step(
    th: np.ndarray,
    opts: NmpcOptions,
    x0: np.ndarray,
    tau_u: float,
    u: np.ndarray,
    grid: np.ndarray,
    k: int,
    work: np.ndarray,
    info: np.ndarray,
    u_applied: np.ndarray,
) -> None:
    """One NMPC sample at grid index k.

    End point x_d(t_k + T_P) and u_d by :func:`pam_axis.control.flatness.flat_point` (with tau_U), Newton
    iteration(s), the first element applied (eq. 19) into ``u_applied``, ``u`` shifted and u_d appended
    (eq. 18).
    """
    m = u.shape[0]
    n = grid.shape[0]
    j = min(k + m, n - 1)
    r = flat_point(th, grid[j, 0], grid[j, 1], grid[j, 2], grid[j, 3], grid[j, 4], grid[j, 5], tau_u)
    xd = work[work.shape[0] - 4 :]  # the last 4 elements: nmpc_iterate leaves them alone
    xd[0], xd[1], xd[2], xd[3] = r[0], r[1], r[2], r[3]
    nmpc_iterate(th, opts, x0, tau_u, u, xd, work, info)
    u_applied[0], u_applied[1] = u[0, 0], u[0, 1]
    for i in range(m - 1):
        u[i, 0], u[i, 1] = u[i + 1, 0], u[i + 1, 1]
    u[m - 1, 0], u[m - 1, 1] = r[4], r[5]
