"""The Riccati recursion of the RTI on its own: the block structure it exploits and a single-input problem.

The solver's tests (``test_rti_qp.py``) have two inputs and a leading block read off by
:func:`~pam_axis.control.rti.riccati.leading_block`; here that function is held to the nonzero pattern
found by numpy, and the recursion with one input to the equality-constrained problem solved as one dense KKT
system.
"""

from __future__ import annotations

import numba
import numpy as np
import pytest

from pam_axis.control.rti.riccati import leading_block, riccati_factor, riccati_solve


def _pattern_block(a: np.ndarray) -> int:
    """Smallest na holding every nonzero of every A_k, from the indices numpy finds."""
    _, rows, cols = np.nonzero(a)
    return int(max(rows.max(initial=-1), cols.max(initial=-1)) + 1)


def test_leading_block_is_the_smallest_block_that_holds_every_nonzero() -> None:
    rng = np.random.default_rng(3)
    n, nx = 9, 5  # more stages than states: the stage loop is not the state loop
    cases = [np.zeros((n, nx, nx))]
    for k, i, j, value in ((8, 2, 0, -0.7), (0, 0, 3, 1.0), (4, 1, 1, 1.0), (8, 4, 4, -1.0), (3, 0, 0, 2.5)):
        a = np.zeros((n, nx, nx))
        a[:, :1, :1] = 1.0 + rng.uniform(0.0, 1.0, (n, 1, 1))  # a nonzero 1 x 1 block in every stage
        a[:, 0, 0] *= rng.choice([-1.0, 1.0], n)
        a[k, i, j] = value  # one entry, in one stage, decides
        cases.append(a)
    full = rng.standard_normal((n, nx, nx))
    cases.append(full)
    blocks = [leading_block(a) for a in cases]
    assert blocks == [_pattern_block(a) for a in cases]
    assert blocks == [0, 3, 4, 2, 5, 1, 5]


def _problem(rng: np.random.Generator, n: int, nx: int, nu: int) -> dict[str, np.ndarray]:
    """Random strictly convex LQ problem (the stage Hessians [[Q, S^T], [S, R]] positive definite)."""
    a = np.array([np.eye(nx) + 0.3 * rng.standard_normal((nx, nx)) / np.sqrt(nx) for _ in range(n)])
    b = rng.standard_normal((n, nx, nu))
    q = np.empty((n + 1, nx, nx))
    s = np.empty((n, nu, nx))
    r = np.empty((n, nu, nu))
    for k in range(n + 1):
        m = rng.standard_normal((nx + nu, nx + nu))
        h = m @ m.T + 0.5 * np.eye(nx + nu)
        q[k] = h[:nx, :nx]
        if k < n:
            s[k], r[k] = h[nx:, :nx], h[nx:, nx:]
    return dict(
        a=a,
        b=b,
        bvec=0.1 * rng.standard_normal((n, nx)),
        q=q,
        s=s,
        r=r,
        qvec=rng.standard_normal((n + 1, nx)),
        rvec=rng.standard_normal((n, nu)),
        x0=rng.standard_normal(nx),
    )


def _dense_kkt(pr: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(x, u) of the LQ problem as one KKT system in all states and inputs, the dynamics its constraints."""
    a, b = pr["a"], pr["b"]
    n, nx, nu = b.shape
    nw = (n + 1) * nx + n * nu
    hess = np.zeros((nw, nw))
    grad = np.zeros(nw)

    def xs(k: int) -> slice:
        return slice(k * nx, (k + 1) * nx)

    def us(k: int) -> slice:
        return slice((n + 1) * nx + k * nu, (n + 1) * nx + (k + 1) * nu)

    for k in range(n + 1):
        hess[xs(k), xs(k)] = pr["q"][k]
        grad[xs(k)] = pr["qvec"][k]
    for k in range(n):
        hess[us(k), us(k)] = pr["r"][k]
        hess[us(k), xs(k)] = pr["s"][k]
        hess[xs(k), us(k)] = pr["s"][k].T
        grad[us(k)] = pr["rvec"][k]
    con = np.zeros(((n + 1) * nx, nw))
    rhs = np.zeros((n + 1) * nx)
    con[:nx, xs(0)] = np.eye(nx)
    rhs[:nx] = pr["x0"]
    for k in range(n):
        rows = slice((k + 1) * nx, (k + 2) * nx)
        con[rows, xs(k + 1)] = np.eye(nx)
        con[rows, xs(k)] = -a[k]
        con[rows, us(k)] = -b[k]
        rhs[rows] = pr["bvec"][k]
    kkt = np.block([[hess, con.T], [con, np.zeros((con.shape[0], con.shape[0]))]])
    w = np.linalg.solve(kkt, np.concatenate([-grad, rhs]))[:nw]
    return w[: (n + 1) * nx].reshape(n + 1, nx), w[(n + 1) * nx :].reshape(n, nu)


@numba.njit(cache=True)
def _riccati_3_3_1(a, b, bvec, q, s, r, qvec, rvec, x0, p, gain, lfac, pa, pb, rt, st, x, u, pvec, kff, v):
    if riccati_factor(a, b, q, s, r, p, gain, lfac, pa, pb, rt, st, 3, 3, 1):
        riccati_solve(a, b, bvec, qvec, rvec, x0, p, gain, lfac, x, u, pvec, kff, v, 3, 3, 1)
        return True
    return False


@numba.njit(cache=True)
def _riccati_3_3_3(a, b, bvec, q, s, r, qvec, rvec, x0, p, gain, lfac, pa, pb, rt, st, x, u, pvec, kff, v):
    if riccati_factor(a, b, q, s, r, p, gain, lfac, pa, pb, rt, st, 3, 3, 3):
        riccati_solve(a, b, bvec, qvec, rvec, x0, p, gain, lfac, x, u, pvec, kff, v, 3, 3, 3)
        return True
    return False


#: Factor and solve with (na, nx, nu) as compile-time constants, as the solver calls them.
RICCATI = {1: _riccati_3_3_1, 3: _riccati_3_3_3}


def _riccati(pr: dict[str, np.ndarray]) -> tuple[bool, np.ndarray, np.ndarray]:
    """(factorised, x, u) of :func:`riccati_factor` and :func:`riccati_solve` on the problem ``pr``."""
    n, nx, nu = pr["b"].shape
    x, u = np.full((n + 1, nx), np.nan), np.full((n, nu), np.nan)
    work = dict(
        p=np.empty((n + 1, nx, nx)),
        gain=np.empty((n, nu, nx)),
        lfac=np.zeros((n, nu, nu)),
        pa=np.empty((nx, nx)),
        pb=np.empty((nx, nu)),
        rt=np.empty((nu, nu)),
        st=np.empty((nu, nx)),
        pvec=np.empty((n + 1, nx)),
        kff=np.empty((n, nu)),
        v=np.empty(nx),
    )
    ok = RICCATI[nu](**pr, **work, x=x, u=u)
    return ok, x, u


@pytest.mark.parametrize("nu", [1, 3])
def test_riccati_with_one_and_three_inputs_is_the_dense_kkt_solution(nu: int) -> None:
    """Dimensions the solver's tests do not have, and affine terms b_k all negative or all zero in a stage."""
    rng = np.random.default_rng(5 + nu)
    n = 10
    pr = _problem(rng, n, 3, nu)
    pr["bvec"][2] = -np.abs(pr["bvec"][2]) - 0.05  # every entry negative
    pr["bvec"][5] = 0.0  # none (a stage of single shooting)
    ok, x, u = _riccati(pr)
    assert ok
    x_ref, u_ref = _dense_kkt(pr)
    np.testing.assert_allclose(u, u_ref, rtol=0, atol=1e-10 * max(1.0, np.abs(u_ref).max()))
    np.testing.assert_allclose(x, x_ref, rtol=0, atol=1e-10 * max(1.0, np.abs(x_ref).max()))


@pytest.mark.parametrize("pivot", [0.0, -0.5, -1e6])
@pytest.mark.parametrize("nu", [1, 3])
def test_riccati_refuses_an_input_hessian_that_is_not_positive_definite(nu: int, pivot: float) -> None:
    """Rt_0 = R_0 + B_0^T P_1 B_0 with its last pivot ``pivot``: not strictly convex in u, refused.

    The last input acts on nothing (its column of B_0 zero) and costs nothing but its diagonal entry of R_0
    (its rows of S_0 and R_0 zero otherwise), so the last pivot of Rt_0 is exactly that entry. Stage 0 is the
    recursion's last: no later stage can refuse the NaN an accepted pivot leaves.
    """
    rng = np.random.default_rng(9)
    n = 4
    pr = _problem(rng, n, 3, nu)
    pr["b"][0][:, -1] = 0.0
    pr["r"][0][-1, :] = pr["r"][0][:, -1] = pr["s"][0][-1, :] = 0.0
    pr["r"][0][-1, -1] = pivot
    assert not _riccati(pr)[0]
    pr["r"][0][-1, -1] = 0.5  # the same problem with a positive pivot is solved
    assert _riccati(pr)[0]
