"""Box-constrained OCP-QP: primal-dual interior point (Mehrotra predictor-corrector) on the Riccati recursion.

The problem is the LQ problem of :mod:`pam_axis.control.rti.riccati` with simple bounds on the inputs,

    lb_k <= u_k <= ub_k,   k = 0 .. N-1.

With slacks t_l = u - lb, t_u = ub - u and multipliers z_l, z_u >= 0, a Newton step on the perturbed KKT
conditions (t z = sigma mu) eliminates the slacks and multipliers stage by stage: it is the LQ problem with
R_k + diag(z_l / t_l + z_u / t_u) and a modified r_k, solved by one Riccati factorisation and two solves
(predictor with sigma = 0, then the corrector with sigma = (mu_aff / mu)^3 and the second-order term), as
HPIPM and acados do for the stage-wise structure. Cost per iteration is O(N (nx^3 + nu^3)).

Before any interior-point iteration the unconstrained LQ optimum is computed; when it satisfies the bounds
it is the solution of the convex QP (all multipliers zero) and no iteration is needed - the usual case of a
warm-started real-time iteration away from the valve limits.

Termination: mu = mean(t z) <= ``tol`` and the stationarity residual of the start point reduced by the
accepted steps, prod (1 - alpha), below ``tol`` (each Newton step solves the linear KKT part exactly).
"""

from __future__ import annotations

import numba
import numpy as np

from pam_axis.control.rti.riccati import riccati_factor, riccati_solve

#: Status codes returned by :func:`solve_box_qp`.
QP_OK = 0
QP_MAX_ITER = 1
QP_NOT_CONVEX = 2

#: Fraction of the distance to the boundary an interior-point step may cover.
STEP_FRACTION = 0.995


@numba.njit(cache=True)
def qp_work_size(n: int, nx: int, nu: int) -> int:
    """Length of the float64 scratch buffer :func:`solve_box_qp` needs."""
    return (
        (n + 1) * nx * nx  # p
        + n * nu * nx  # gain
        + 2 * n * nu * nu  # lfac, r modified
        + nx * nx
        + nx * nu
        + nu * nu
        + nu * nx  # pa, pb, rt, st
        + (n + 1) * nx  # pvec
        + (n + 1) * nx  # x candidate
        + 11 * n * nu  # kff, r vec mod, t_l, t_u, z_l, z_u, u candidate, du_aff, dzl_aff, dzu_aff, sigma
        + nx  # v
    )


@numba.njit(cache=True)
def _max_step(t: np.ndarray, dt: np.ndarray, alpha: float) -> float:
    """Largest alpha' <= alpha with t + alpha' dt >= 0 (flat views)."""
    for i in range(t.shape[0]):
        if dt[i] < 0.0:
            a = -t[i] / dt[i]
            if a < alpha:
                alpha = a
    return alpha


@numba.njit(cache=True)
def solve_box_qp(
    a: np.ndarray,
    b: np.ndarray,
    bvec: np.ndarray,
    q: np.ndarray,
    s: np.ndarray,
    r: np.ndarray,
    qvec: np.ndarray,
    rvec: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    x0: np.ndarray,
    x: np.ndarray,
    u: np.ndarray,
    work: np.ndarray,
    tol: float,
    max_iter: int,
    na: int,
    nx: int,
    nu: int,
) -> tuple[int, int]:
    """Solve the box-constrained OCP-QP; returns (status, interior-point iterations).

    Parameters
    ----------
    a, b, bvec, q, s, r, qvec, rvec, x0 : numpy.ndarray
        The LQ problem (:mod:`pam_axis.control.rti.riccati`).
    lb, ub : numpy.ndarray
        Input bounds, (N, nu), lb < ub.
    x, u : numpy.ndarray
        Out: the solution, (N+1, nx) and (N, nu).
    work : numpy.ndarray
        Scratch of :func:`qp_work_size` (N, nx, nu) elements; on return its multiplier blocks hold z_l, z_u
        (see :func:`multipliers`).
    tol : float
        Tolerance on mu and on the relative stationarity residual.
    max_iter : int
        Interior-point iterations at most (status ``QP_MAX_ITER`` when reached; x, u then hold the
        last, strictly feasible iterate).
    na : int
        Every A_k is zero outside its leading na x na block
        (:func:`~pam_axis.control.rti.riccati.leading_block`; na = nx in general).
    nx, nu : int
        The state and input dimensions. ``na``, ``nx``, ``nu`` are compile-time constants (see
        :func:`~pam_axis.control.rti.riccati.riccati_factor`).
    """
    numba.literally(na)
    numba.literally(nx)
    numba.literally(nu)
    n = a.shape[0]
    o = 0
    p = work[o : o + (n + 1) * nx * nx].reshape((n + 1, nx, nx))
    o += (n + 1) * nx * nx
    gain = work[o : o + n * nu * nx].reshape((n, nu, nx))
    o += n * nu * nx
    lfac = work[o : o + n * nu * nu].reshape((n, nu, nu))
    o += n * nu * nu
    rm = work[o : o + n * nu * nu].reshape((n, nu, nu))
    o += n * nu * nu
    pa = work[o : o + nx * nx].reshape((nx, nx))
    o += nx * nx
    pb = work[o : o + nx * nu].reshape((nx, nu))
    o += nx * nu
    rt = work[o : o + nu * nu].reshape((nu, nu))
    o += nu * nu
    st = work[o : o + nu * nx].reshape((nu, nx))
    o += nu * nx
    pvec = work[o : o + (n + 1) * nx].reshape((n + 1, nx))
    o += (n + 1) * nx
    xc = work[o : o + (n + 1) * nx].reshape((n + 1, nx))
    o += (n + 1) * nx
    # eleven (N, nu) blocks as views of one (11, N, nu) block (no list: nothing allocated per call)
    blk = work[o : o + 11 * n * nu].reshape((11, n, nu))
    o += 11 * n * nu
    kff, rv, tl, tu, zl, zu, uc = blk[0], blk[1], blk[2], blk[3], blk[4], blk[5], blk[6]
    du_aff, dzl_aff, dzu_aff, sig = blk[7], blk[8], blk[9], blk[10]
    v = work[o : o + nx]

    # 1. unconstrained LQ optimum
    if not riccati_factor(a, b, q, s, r, p, gain, lfac, pa, pb, rt, st, na, nx, nu):
        return QP_NOT_CONVEX, 0
    riccati_solve(a, b, bvec, qvec, rvec, x0, p, gain, lfac, x, u, pvec, kff, v, na, nx, nu)
    feasible = True
    for k in range(n):
        for i in range(nu):
            zl[k, i] = 0.0
            zu[k, i] = 0.0
            if u[k, i] < lb[k, i] or u[k, i] > ub[k, i]:
                feasible = False
    if feasible:
        return QP_OK, 0

    # 2. interior point from the unconstrained optimum pushed strictly inside the box
    ncon = 2 * n * nu
    mu = 0.0
    for k in range(n):
        for i in range(nu):
            w = ub[k, i] - lb[k, i]
            d = 0.05 * w
            uk = min(max(u[k, i], lb[k, i] + d), ub[k, i] - d)
            u[k, i] = uk
            tl[k, i] = uk - lb[k, i]
            tu[k, i] = ub[k, i] - uk
            zl[k, i] = 1.0
            zu[k, i] = 1.0
            mu += tl[k, i] + tu[k, i]
    mu /= ncon
    infeas = 1.0
    tlf = tl.reshape(-1)
    tuf = tu.reshape(-1)
    zlf = zl.reshape(-1)
    zuf = zu.reshape(-1)
    for it in range(1, max_iter + 1):
        for k in range(n):
            for i in range(nu):
                sig[k, i] = zl[k, i] / tl[k, i] + zu[k, i] / tu[k, i]
                for j in range(nu):
                    rm[k, i, j] = r[k, i, j]
                rm[k, i, i] += sig[k, i]
        if not riccati_factor(a, b, q, s, rm, p, gain, lfac, pa, pb, rt, st, na, nx, nu):
            return QP_NOT_CONVEX, it
        # predictor (affine scaling)
        for k in range(n):
            for i in range(nu):
                rv[k, i] = rvec[k, i] - sig[k, i] * u[k, i]
        riccati_solve(a, b, bvec, qvec, rv, x0, p, gain, lfac, xc, uc, pvec, kff, v, na, nx, nu)
        for k in range(n):
            for i in range(nu):
                d = uc[k, i] - u[k, i]
                du_aff[k, i] = d
                dzl_aff[k, i] = -zl[k, i] - zl[k, i] / tl[k, i] * d
                dzu_aff[k, i] = -zu[k, i] + zu[k, i] / tu[k, i] * d
        duf = du_aff.reshape(-1)
        alpha = 1.0
        alpha = _max_step(tlf, duf, alpha)
        for i in range(duf.shape[0]):
            if duf[i] > 0.0:
                aa = tuf[i] / duf[i]
                if aa < alpha:
                    alpha = aa
        alpha = _max_step(zlf, dzl_aff.reshape(-1), alpha)
        alpha = _max_step(zuf, dzu_aff.reshape(-1), alpha)
        mu_aff = 0.0
        for k in range(n):
            for i in range(nu):
                d = alpha * du_aff[k, i]
                mu_aff += (tl[k, i] + d) * (zl[k, i] + alpha * dzl_aff[k, i])
                mu_aff += (tu[k, i] - d) * (zu[k, i] + alpha * dzu_aff[k, i])
        mu_aff /= ncon
        sigma = (mu_aff / mu) ** 3 if mu > 0.0 else 0.0
        sm = sigma * mu
        # corrector: centring plus the second-order term, same factorisation
        for k in range(n):
            for i in range(nu):
                cl = sm - du_aff[k, i] * dzl_aff[k, i]
                cu = sm + du_aff[k, i] * dzu_aff[k, i]
                rv[k, i] = rvec[k, i] - sig[k, i] * u[k, i] - cl / tl[k, i] + cu / tu[k, i]
                dzl_aff[k, i] = cl  # keep the targets for the multiplier step
                dzu_aff[k, i] = cu
        riccati_solve(a, b, bvec, qvec, rv, x0, p, gain, lfac, xc, uc, pvec, kff, v, na, nx, nu)
        for k in range(n):
            for i in range(nu):
                d = uc[k, i] - u[k, i]
                du_aff[k, i] = d
                cl = dzl_aff[k, i]
                cu = dzu_aff[k, i]
                dzl_aff[k, i] = cl / tl[k, i] - zl[k, i] - zl[k, i] / tl[k, i] * d
                dzu_aff[k, i] = cu / tu[k, i] - zu[k, i] + zu[k, i] / tu[k, i] * d
        alpha = 1.0 / STEP_FRACTION
        alpha = _max_step(tlf, duf, alpha)
        for i in range(duf.shape[0]):
            if duf[i] > 0.0:
                aa = tuf[i] / duf[i]
                if aa < alpha:
                    alpha = aa
        alpha = _max_step(zlf, dzl_aff.reshape(-1), alpha)
        alpha = _max_step(zuf, dzu_aff.reshape(-1), alpha)
        alpha = min(1.0, STEP_FRACTION * alpha)
        mu = 0.0
        for k in range(n):
            for i in range(nu):
                d = alpha * du_aff[k, i]
                u[k, i] += d
                tl[k, i] += d
                tu[k, i] -= d
                zl[k, i] += alpha * dzl_aff[k, i]
                zu[k, i] += alpha * dzu_aff[k, i]
                mu += tl[k, i] * zl[k, i] + tu[k, i] * zu[k, i]
        mu /= ncon
        infeas *= 1.0 - alpha
        if mu <= tol and infeas <= tol:
            _simulate(a, b, bvec, x0, u, x)
            if _polish(
                a, b, bvec, q, s, r, qvec, rvec, lb, ub, x0, x, u, tl, tu, zl, zu, work, tol, na, nx, nu
            ):
                return QP_OK, it
            return QP_OK, it
    _simulate(a, b, bvec, x0, u, x)
    _polish(a, b, bvec, q, s, r, qvec, rvec, lb, ub, x0, x, u, tl, tu, zl, zu, work, tol, na, nx, nu)
    return QP_MAX_ITER, max_iter


@numba.njit(cache=True)
def _simulate(
    a: np.ndarray, b: np.ndarray, bvec: np.ndarray, x0: np.ndarray, u: np.ndarray, x: np.ndarray
) -> None:
    n = a.shape[0]
    nx = a.shape[1]
    nu = b.shape[2]
    for i in range(nx):
        x[0, i] = x0[i]
    for k in range(n):
        for i in range(nx):
            acc = bvec[k, i]
            for m in range(nx):
                acc += a[k, i, m] * x[k, m]
            for m in range(nu):
                acc += b[k, i, m] * u[k, m]
            x[k + 1, i] = acc


@numba.njit(cache=True)
def input_gradient(
    a: np.ndarray,
    b: np.ndarray,
    q: np.ndarray,
    s: np.ndarray,
    r: np.ndarray,
    qvec: np.ndarray,
    rvec: np.ndarray,
    x: np.ndarray,
    u: np.ndarray,
    grad: np.ndarray,
) -> None:
    """Reduced gradient of the cost with respect to u_k along (x, u) by the costate recursion, into ``grad``.

    pi_N = Q_N x_N + q_N, pi_k = Q_k x_k + S_k^T u_k + q_k + A_k^T pi_{k+1};
    grad_k = R_k u_k + S_k x_k + r_k + B_k^T pi_{k+1}. At the QP's solution grad = z_l - z_u.
    """
    n = a.shape[0]
    nx = a.shape[1]
    nu = b.shape[2]
    pi = np.empty(nx)
    pn = np.empty(nx)
    for i in range(nx):
        acc = qvec[n, i]
        for m in range(nx):
            acc += q[n, i, m] * x[n, m]
        pi[i] = acc
    for k in range(n - 1, -1, -1):
        for i in range(nu):
            acc = rvec[k, i]
            for m in range(nu):
                acc += r[k, i, m] * u[k, m]
            for m in range(nx):
                acc += s[k, i, m] * x[k, m] + b[k, m, i] * pi[m]
            grad[k, i] = acc
        for i in range(nx):
            acc = qvec[k, i]
            for m in range(nx):
                acc += q[k, i, m] * x[k, m] + a[k, m, i] * pi[m]
            for m in range(nu):
                acc += s[k, m, i] * u[k, m]
            pn[i] = acc
        for i in range(nx):
            pi[i] = pn[i]


@numba.njit(cache=True)
def _polish(
    a: np.ndarray,
    b: np.ndarray,
    bvec: np.ndarray,
    q: np.ndarray,
    s: np.ndarray,
    r: np.ndarray,
    qvec: np.ndarray,
    rvec: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    x0: np.ndarray,
    x: np.ndarray,
    u: np.ndarray,
    tl: np.ndarray,
    tu: np.ndarray,
    zl: np.ndarray,
    zu: np.ndarray,
    work: np.ndarray,
    tol: float,
    na: int,
    nx: int,
    nu: int,
) -> bool:
    """Polish an interior-point iterate by an active-set step.

    Fix the inputs whose multiplier exceeds their slack at the bound and solve the remaining
    equality-constrained LQ problem exactly (same Riccati recursion, each fixed input decoupled: its column of
    B, row of S and row / column of R moved into the vectors). Accepted when the result lies in the box and
    the multipliers recovered from the costates have the right signs (all within ``tol`` relative); then x, u
    and z_l, z_u are replaced. Returns whether it was accepted.
    """
    numba.literally(na)
    numba.literally(nx)
    numba.literally(nu)
    n = a.shape[0]
    fix = np.zeros((n, nu))
    val = np.zeros((n, nu))
    for k in range(n):
        for i in range(nu):
            if zl[k, i] > tl[k, i]:
                fix[k, i] = 1.0
                val[k, i] = lb[k, i]
            elif zu[k, i] > tu[k, i]:
                fix[k, i] = 1.0
                val[k, i] = ub[k, i]
    b2 = b.copy()
    bv2 = bvec.copy()
    s2 = s.copy()
    r2 = r.copy()
    qv2 = qvec.copy()
    rv2 = rvec.copy()
    for k in range(n):
        for i in range(nu):
            if fix[k, i] == 0.0:
                continue
            c = val[k, i]
            for m in range(nx):
                bv2[k, m] += b2[k, m, i] * c
                b2[k, m, i] = 0.0
                qv2[k, m] += s2[k, i, m] * c
                s2[k, i, m] = 0.0
            for j in range(nu):
                if j != i:
                    rv2[k, j] += r2[k, j, i] * c
                    r2[k, j, i] = 0.0
                    r2[k, i, j] = 0.0
            r2[k, i, i] = 1.0
            rv2[k, i] = -c
    nxw = (n + 1) * nx * nx + n * nu * nx + n * nu * nu
    p = work[: (n + 1) * nx * nx].reshape((n + 1, nx, nx))
    gain = work[(n + 1) * nx * nx : (n + 1) * nx * nx + n * nu * nx].reshape((n, nu, nx))
    lfac = work[(n + 1) * nx * nx + n * nu * nx : nxw].reshape((n, nu, nu))
    x2 = np.empty_like(x)
    u2 = np.empty_like(u)
    if not riccati_factor(
        a,
        b2,
        q,
        s2,
        r2,
        p,
        gain,
        lfac,
        np.empty((nx, nx)),
        np.empty((nx, nu)),
        np.empty((nu, nu)),
        np.empty((nu, nx)),
        na,
        nx,
        nu,
    ):
        return False
    riccati_solve(
        a,
        b2,
        bv2,
        qv2,
        rv2,
        x0,
        p,
        gain,
        lfac,
        x2,
        u2,
        np.empty((n + 1, nx)),
        np.empty((n, nu)),
        np.empty(nx),
        na,
        nx,
        nu,
    )
    grad = np.empty((n, nu))
    for k in range(n):
        for i in range(nu):
            if fix[k, i] != 0.0:
                u2[k, i] = val[k, i]
    _simulate(a, b, bvec, x0, u2, x2)
    input_gradient(a, b, q, s, r, qvec, rvec, x2, u2, grad)
    gscale = 1.0
    for k in range(n):
        for i in range(nu):
            gscale = max(gscale, abs(grad[k, i]))
    for k in range(n):
        for i in range(nu):
            w = ub[k, i] - lb[k, i]
            if u2[k, i] < lb[k, i] - tol * w or u2[k, i] > ub[k, i] + tol * w:
                return False
            g = grad[k, i]
            if fix[k, i] != 0.0:
                if val[k, i] == lb[k, i] and g < -tol * gscale:
                    return False
                if val[k, i] == ub[k, i] and g > tol * gscale:
                    return False
    for k in range(n):
        for i in range(nu):
            u[k, i] = min(max(u2[k, i], lb[k, i]), ub[k, i])
            g = grad[k, i] if fix[k, i] != 0.0 else 0.0
            zl[k, i] = max(g, 0.0)
            zu[k, i] = max(-g, 0.0)
    _simulate(a, b, bvec, x0, u, x)
    return True


def multipliers(work: np.ndarray, n: int, nx: int, nu: int) -> tuple[np.ndarray, np.ndarray]:
    """Return copies of the bound multipliers (z_l, z_u), each (N, nu), left in ``work`` by the solver."""
    o = (n + 1) * nx * nx + n * nu * nx + 2 * n * nu * nu + nx * nx + nx * nu + nu * nu + nu * nx
    o += 2 * (n + 1) * nx + 4 * n * nu
    zl = work[o : o + n * nu].reshape((n, nu)).copy()
    zu = work[o + n * nu : o + 2 * n * nu].reshape((n, nu)).copy()
    return zl, zu
