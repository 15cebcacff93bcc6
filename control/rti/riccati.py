"""Riccati recursion for the equality-constrained linear-quadratic optimal control problem (LQ).

The stage-structured problem, stages k = 0 .. N-1 and the terminal stage N::

    min  sum_k  0.5 [x_k; u_k]^T [[Q_k, S_k^T], [S_k, R_k]] [x_k; u_k] + q_k^T x_k + r_k^T u_k
         + 0.5 x_N^T Q_N x_N + q_N^T x_N
    s.t. x_{k+1} = A_k x_k + B_k u_k + b_k,   x_0 given,

is solved in O(N) by the backward recursion (P_N = Q_N)::

    Rt_k = R_k + B_k^T P_{k+1} B_k,   St_k = S_k + B_k^T P_{k+1} A_k,   Qt_k = Q_k + A_k^T P_{k+1} A_k,
    K_k  = -Rt_k^{-1} St_k,           P_k  = Qt_k + St_k^T K_k,

with Rt_k factorised by Cholesky (:func:`riccati_factor`), and for the vectors (:func:`riccati_solve`)

    v = P_{k+1} b_k + p_{k+1},  rt_k = r_k + B_k^T v,  qt_k = q_k + A_k^T v,
    k_k = -Rt_k^{-1} rt_k,       p_k = qt_k + K_k^T rt_k,

followed by the forward pass u_k = K_k x_k + k_k, x_{k+1} = A_k x_k + B_k u_k + b_k. The factorisation depends
only on the matrices, so an interior-point method (:mod:`pam_axis.control.rti.qp`) that changes R_k and the
vectors factorises once per iteration and solves twice (predictor and corrector). Everything is compiled with
numba; no allocation inside the kernels beyond the caller's work arrays.
"""

from __future__ import annotations

import numba
import numpy as np

import pam_axis.control.model  # noqa: F401  (refreshes the kernel cache when any kernel source changed)


@numba.njit(cache=True)
def _cholesky(a: np.ndarray, el: np.ndarray, n: int) -> bool:
    """Lower Cholesky factor of the n x n SPD matrix ``a`` into ``el``; False when a pivot is not positive.

    n is a compile-time constant (the loops unrolled, as in :func:`riccati_factor`).
    """
    numba.literally(n)
    for j in range(n):
        d = a[j, j]
        for k in range(j):
            d -= el[j, k] * el[j, k]
        if not d > 0.0:
            return False
        el[j, j] = np.sqrt(d)
        for i in range(j + 1, n):
            v = a[i, j]
            for k in range(j):
                v -= el[i, k] * el[j, k]
            el[i, j] = v / el[j, j]
        for i in range(j):
            el[i, j] = 0.0
    return True


@numba.njit(cache=True)
def _chol_solve(el: np.ndarray, rhs: np.ndarray, n: int) -> None:
    """Solve (L L^T) y = rhs in place (n x n, a compile-time constant as for :func:`_cholesky`)."""
    numba.literally(n)
    for i in range(n):
        v = rhs[i]
        for k in range(i):
            v -= el[i, k] * rhs[k]
        rhs[i] = v / el[i, i]
    for i in range(n - 1, -1, -1):
        v = rhs[i]
        for k in range(i + 1, n):
            v -= el[k, i] * rhs[k]
        rhs[i] = v / el[i, i]


@numba.njit(cache=True)
def riccati_factor(
    a: np.ndarray,
    b: np.ndarray,
    q: np.ndarray,
    s: np.ndarray,
    r: np.ndarray,
    p: np.ndarray,
    gain: np.ndarray,
    lfac: np.ndarray,
    pa: np.ndarray,
    pb: np.ndarray,
    rt: np.ndarray,
    st: np.ndarray,
    na: int,
    nx: int,
    nu: int,
) -> bool:
    """Backward Riccati factorisation.

    Parameters
    ----------
    a, b, q, s, r : numpy.ndarray
        The problem's matrices A_k (N, nx, nx), B_k (N, nx, nu), Q_k (N+1, nx, nx), S_k (N, nu, nx) and
        R_k (N, nu, nu).
    p : numpy.ndarray
        Out: the cost-to-go Hessians P_k, (N+1, nx, nx).
    gain : numpy.ndarray
        Out: the feedback gains K_k, (N, nu, nx).
    lfac : numpy.ndarray
        Out: the Cholesky factors of Rt_k, (N, nu, nu).
    pa, pb, rt, st : numpy.ndarray
        Scratch, (nx, nx), (nx, nu), (nu, nu) and (nu, nx).
    na : int
        Every A_k is zero outside its leading na x na block (:func:`leading_block`; na = nx in general).
    nx, nu : int
        The state and input dimensions (``a.shape[1]``, ``b.shape[2]``).

    Returns
    -------
    False when some Rt_k is not positive definite (the problem is not strictly convex in u).

    Notes
    -----
    ``na``, ``nx`` and ``nu`` are compile-time constants (``numba.literally``): each set of dimensions
    gets its own machine code with the small loops unrolled, 2-3x faster than loops over run-time sizes.
    """
    numba.literally(na)
    numba.literally(nx)
    numba.literally(nu)
    n = a.shape[0]
    for i in range(nx):
        for j in range(nx):
            p[n, i, j] = q[n, i, j]
    for k in range(n - 1, -1, -1):
        pk1 = p[k + 1]
        ak = a[k]
        bk = b[k]
        for i in range(nx):
            for j in range(na):
                acc = 0.0
                for m in range(na):
                    acc += pk1[i, m] * ak[m, j]
                pa[i, j] = acc
            for j in range(na, nx):
                pa[i, j] = 0.0
            for j in range(nu):
                acc = 0.0
                for m in range(nx):
                    acc += pk1[i, m] * bk[m, j]
                pb[i, j] = acc
        for i in range(nu):
            for j in range(nu):
                acc = r[k, i, j]
                for m in range(nx):
                    acc += bk[m, i] * pb[m, j]
                rt[i, j] = acc
            for j in range(nx):
                acc = s[k, i, j]
                if j < na:  # pa's columns from na on are zero
                    for m in range(nx):
                        acc += bk[m, i] * pa[m, j]
                st[i, j] = acc
        if not _cholesky(rt, lfac[k], nu):
            return False
        lk = lfac[k]
        gk = gain[k]
        dinv = rt[0]  # Rt_k is factorised: its scratch row holds the pivots' reciprocals for the gain
        for i in range(nu):
            dinv[i] = 1.0 / lk[i, i]
        # K = -Rt^{-1} St, column by column through the factor (products by the reciprocals)
        for j in range(nx):
            for i in range(nu):
                v = -st[i, j]
                for m in range(i):
                    v -= lk[i, m] * gk[m, j]
                gk[i, j] = v * dinv[i]
            for i in range(nu - 1, -1, -1):
                v = gk[i, j]
                for m in range(i + 1, nu):
                    v -= lk[m, i] * gk[m, j]
                gk[i, j] = v * dinv[i]
        pk = p[k]
        for i in range(nx):
            for j in range(i, nx):
                acc = q[k, i, j]
                if i < na and j < na:
                    for m in range(na):
                        acc += ak[m, i] * pa[m, j]
                for m in range(nu):
                    acc += st[m, i] * gk[m, j]
                pk[i, j] = acc
        for i in range(nx):
            for j in range(i):
                pk[i, j] = pk[j, i]
    return True


@numba.njit(cache=True)
def riccati_solve(
    a: np.ndarray,
    b: np.ndarray,
    bvec: np.ndarray,
    qvec: np.ndarray,
    rvec: np.ndarray,
    x0: np.ndarray,
    p: np.ndarray,
    gain: np.ndarray,
    lfac: np.ndarray,
    x: np.ndarray,
    u: np.ndarray,
    pvec: np.ndarray,
    kff: np.ndarray,
    v: np.ndarray,
    na: int,
    nx: int,
    nu: int,
) -> None:
    """Backward vector pass and forward simulation with the factorisation of :func:`riccati_factor`.

    Parameters
    ----------
    a, b : numpy.ndarray
        The dynamics matrices, as for :func:`riccati_factor`.
    bvec : numpy.ndarray
        The affine terms b_k, (N, nx).
    qvec, rvec : numpy.ndarray
        The linear cost terms q_k (N+1, nx) and r_k (N, nu).
    x0 : numpy.ndarray
        The initial state, (nx,).
    p, gain, lfac : numpy.ndarray
        The factorisation (:func:`riccati_factor`).
    x, u : numpy.ndarray
        Out: the optimal trajectory, (N+1, nx) and (N, nu).
    pvec : numpy.ndarray
        Out: p_k, (N+1, nx) (the costate is P_k x_k + p_k).
    kff : numpy.ndarray
        Out: the feed-forward terms k_k, (N, nu).
    v : numpy.ndarray
        Scratch, (nx,).
    na, nx, nu : int
        As for :func:`riccati_factor` (compile-time constants).
    """
    numba.literally(na)
    numba.literally(nx)
    numba.literally(nu)
    n = a.shape[0]
    for i in range(nx):
        pvec[n, i] = qvec[n, i]
    for k in range(n - 1, -1, -1):
        pk1 = p[k + 1]
        affine = False  # b_k = 0 (e.g. single shooting): v = p_{k+1} without the product
        for m in range(nx):
            if bvec[k, m] != 0.0:
                affine = True
        for i in range(nx):
            acc = pvec[k + 1, i]
            if affine:
                for m in range(nx):
                    acc += pk1[i, m] * bvec[k, m]
            v[i] = acc
        rk = kff[k]
        for i in range(nu):
            acc = rvec[k, i]
            for m in range(nx):
                acc += b[k, m, i] * v[m]
            rk[i] = acc
        for i in range(nx):
            acc = qvec[k, i]
            if i < na:
                for m in range(na):
                    acc += a[k, m, i] * v[m]
            for m in range(nu):
                acc += gain[k, m, i] * rk[m]
            pvec[k, i] = acc
        # k_k = -Rt^{-1} rt
        _chol_solve(lfac[k], rk, nu)
        for i in range(nu):
            rk[i] = -rk[i]
    for i in range(nx):
        x[0, i] = x0[i]
    for k in range(n):
        for i in range(nu):
            acc = kff[k, i]
            for m in range(nx):
                acc += gain[k, i, m] * x[k, m]
            u[k, i] = acc
        for i in range(nx):
            acc = bvec[k, i]
            if i < na:
                for m in range(na):
                    acc += a[k, i, m] * x[k, m]
            for m in range(nu):
                acc += b[k, i, m] * u[k, m]
            x[k + 1, i] = acc


@numba.njit(cache=True)
def leading_block(a: np.ndarray) -> int:
    """Smallest na such that every A_k (N, nx, nx) is zero outside its leading na x na block."""
    nx = a.shape[1]
    na = 0
    for k in range(a.shape[0]):
        for i in range(nx):
            for j in range(nx):
                if a[k, i, j] != 0.0:
                    na = max(na, i + 1, j + 1)
    return na
