"""The stage-structured QP solver (Riccati + interior point) against a dense reference (scipy BVLS)."""

from __future__ import annotations

import numba
import numpy as np
import pytest
from scipy.linalg import cholesky, solve_triangular
from scipy.optimize import lsq_linear

from pam_axis.control.rti.qp import (
    QP_MAX_ITER,
    QP_NOT_CONVEX,
    QP_OK,
    _simulate,
    multipliers,
    qp_work_size,
    solve_box_qp,
)
from pam_axis.control.rti.riccati import leading_block


def random_problem(rng: np.random.Generator, n: int, nx: int, nu: int, cond: float) -> dict[str, np.ndarray]:
    """Return a random strictly convex OCP-QP; ``cond`` spreads the eigenvalues of every stage Hessian."""

    def spd(dim: int) -> np.ndarray:
        qm, _ = np.linalg.qr(rng.standard_normal((dim, dim)))
        eig = np.logspace(0.0, -np.log10(cond), dim)
        return qm @ np.diag(eig) @ qm.T

    a = np.array([np.eye(nx) + 0.3 * rng.standard_normal((nx, nx)) / np.sqrt(nx) for _ in range(n)])
    b = rng.standard_normal((n, nx, nu))
    bvec = 0.1 * rng.standard_normal((n, nx))
    q = np.empty((n + 1, nx, nx))
    s = np.empty((n, nu, nx))
    r = np.empty((n, nu, nu))
    for k in range(n):
        h = spd(nx + nu)
        q[k], s[k], r[k] = h[:nx, :nx], h[nx:, :nx], h[nx:, nx:]
    q[n] = spd(nx)
    qvec = rng.standard_normal((n + 1, nx))
    rvec = rng.standard_normal((n, nu))
    x0 = rng.standard_normal(nx)
    return dict(a=a, b=b, bvec=bvec, q=q, s=s, r=r, qvec=qvec, rvec=rvec, x0=x0)


def condensed(pr: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Dense Hessian H and gradient g of the cost in u alone (x eliminated by the dynamics)."""
    a, b, bvec, x0 = pr["a"], pr["b"], pr["bvec"], pr["x0"]
    n, nx, nu = b.shape
    # x = c + G u, stacked x_0 .. x_N
    c = np.zeros(((n + 1) * nx,))
    g = np.zeros(((n + 1) * nx, n * nu))
    c[:nx] = x0
    for k in range(n):
        xs, xn = slice(k * nx, (k + 1) * nx), slice((k + 1) * nx, (k + 2) * nx)
        c[xn] = a[k] @ c[xs] + bvec[k]
        g[xn] = a[k] @ g[xs]
        g[xn, k * nu : (k + 1) * nu] += b[k]
    hxx = np.zeros(((n + 1) * nx, (n + 1) * nx))
    hux = np.zeros((n * nu, (n + 1) * nx))
    huu = np.zeros((n * nu, n * nu))
    for k in range(n + 1):
        hxx[k * nx : (k + 1) * nx, k * nx : (k + 1) * nx] = pr["q"][k]
    for k in range(n):
        hux[k * nu : (k + 1) * nu, k * nx : (k + 1) * nx] = pr["s"][k]
        huu[k * nu : (k + 1) * nu, k * nu : (k + 1) * nu] = pr["r"][k]
    h = g.T @ hxx @ g + hux @ g + g.T @ hux.T + huu
    grad = g.T @ (hxx @ c + pr["qvec"].reshape(-1)) + hux @ c + pr["rvec"].reshape(-1)
    return 0.5 * (h + h.T), grad


def dense_reference(pr: dict[str, np.ndarray], lb: np.ndarray, ub: np.ndarray) -> np.ndarray:
    """Min 0.5 u^T H u + g^T u on the box as bounded least squares |L^T u + L^-1 g|^2 (BVLS, active set)."""
    h, g = condensed(pr)
    el = cholesky(h, lower=True)
    d = -solve_triangular(el, g, lower=True)
    res = lsq_linear(el.T, d, bounds=(lb.reshape(-1), ub.reshape(-1)), method="bvls", tol=1e-15)
    return res.x.reshape(lb.shape)


@numba.njit(cache=True)
def _solve_6_6_2(a, b, bvec, q, s, r, qvec, rvec, lb, ub, x0, x, u, work, tol, max_iter):
    return solve_box_qp(a, b, bvec, q, s, r, qvec, rvec, lb, ub, x0, x, u, work, tol, max_iter, 6, 6, 2)


@numba.njit(cache=True)
def _solve_4_6_2(a, b, bvec, q, s, r, qvec, rvec, lb, ub, x0, x, u, work, tol, max_iter):
    return solve_box_qp(a, b, bvec, q, s, r, qvec, rvec, lb, ub, x0, x, u, work, tol, max_iter, 4, 6, 2)


#: :func:`solve_box_qp` with its dimensions (leading block, states, inputs) as compile-time constants, as the
#: rti kernel calls it. The solver asks for them as literals (``numba.literally``): called from Python with
#: plain ints it is typed again on every call (a second or more each); called from compiled code with
#: constants it is compiled once, and cached.
SOLVERS = {(6, 6, 2): _solve_6_6_2, (4, 6, 2): _solve_4_6_2}


def solve(pr: dict[str, np.ndarray], lb: np.ndarray, ub: np.ndarray, tol: float = 1e-8, max_iter: int = 100):
    n, nx, nu = pr["b"].shape
    x = np.empty((n + 1, nx))
    u = np.empty((n, nu))
    work = np.zeros(qp_work_size(n, nx, nu))
    status, iters = SOLVERS[leading_block(pr["a"]), nx, nu](
        pr["a"],
        pr["b"],
        pr["bvec"],
        pr["q"],
        pr["s"],
        pr["r"],
        pr["qvec"],
        pr["rvec"],
        lb,
        ub,
        pr["x0"],
        x,
        u,
        work,
        tol,
        max_iter,
    )
    return status, iters, x, u, work


@pytest.mark.parametrize("cond", [1.0e1, 1.0e6, 1.0e10])
@pytest.mark.parametrize("seed", range(6))
def test_matches_dense_reference_with_active_bounds(seed: int, cond: float) -> None:
    rng = np.random.default_rng(seed)
    n, nx, nu = 12, 6, 2
    pr = random_problem(rng, n, nx, nu, cond)
    # bounds cutting through the unconstrained optimum: some active, some not
    status, _, _, u_free, _ = solve(pr, np.full((n, nu), -1e30), np.full((n, nu), 1e30))
    assert status == QP_OK
    spread = np.abs(u_free).max()
    lb = u_free - spread * rng.uniform(-0.3, 1.0, (n, nu))
    ub = lb + spread * rng.uniform(0.2, 1.0, (n, nu))
    ref = dense_reference(pr, lb, ub)
    active = np.isclose(ref, lb, rtol=0, atol=1e-9 * spread) | np.isclose(ref, ub, rtol=0, atol=1e-9 * spread)
    assert active.sum() >= 3, "the test problem must have active bounds"
    status, iters, x, u, work = solve(pr, lb, ub)
    assert status == QP_OK
    assert iters >= 1
    np.testing.assert_array_equal(x[0], pr["x0"])
    scale = max(1.0, np.abs(ref).max())
    np.testing.assert_allclose(u, ref, rtol=0, atol=1e-8 * scale)
    # the states are the dynamics' response to u
    for k in range(n):
        np.testing.assert_allclose(
            x[k + 1], pr["a"][k] @ x[k] + pr["b"][k] @ u[k] + pr["bvec"][k], atol=1e-12 * scale
        )
    # multipliers: non-negative, zero off the bounds, and the dense gradient balances them
    zl, zu = multipliers(work, n, nx, nu)
    assert zl.min() >= 0.0 and zu.min() >= 0.0
    h, g = condensed(pr)
    grad = (h @ u.reshape(-1) + g).reshape(n, nu)
    np.testing.assert_allclose(grad - zl + zu, 0.0, atol=1e-8 * max(1.0, np.abs(grad).max()))
    assert np.all((zl == 0.0) | (u == lb)) and np.all((zu == 0.0) | (u == ub))


def test_unconstrained_matches_dense_solve() -> None:
    rng = np.random.default_rng(11)
    n, nx, nu = 20, 6, 2  # the dimensions of the other dense checks: one compiled solver
    pr = random_problem(rng, n, nx, nu, 1e4)
    big = np.full((n, nu), 1e30)
    status, iters, _, u, work = solve(pr, -big, big)
    h, g = condensed(pr)
    ref = np.linalg.solve(h, -g).reshape(n, nu)
    assert status == QP_OK and iters == 0
    zl, zu = multipliers(work, n, nx, nu)
    assert not zl.any() and not zu.any()  # no bound active
    np.testing.assert_allclose(u, ref, rtol=0, atol=1e-9 * max(1.0, np.abs(ref).max()))


def test_structured_dynamics_match_dense_reference() -> None:
    """Check the recursion that skips a zero block of A_k against the dense solution.

    A_k is zero outside a leading block (the RTI's state augmented by the previous input).
    """
    rng = np.random.default_rng(21)
    n, nx, nu = 15, 6, 2
    pr = random_problem(rng, n, nx, nu, 1e3)
    pr["a"][:, 4:, :] = 0.0
    pr["a"][:, :, 4:] = 0.0
    pr["b"][:, 4:, :] = np.eye(2)
    _, _, _, u_free, _ = solve(pr, np.full((n, nu), -1e30), np.full((n, nu), 1e30))
    lb = u_free - 0.2 * np.abs(u_free).max()
    ub = u_free + rng.uniform(-0.1, 0.3, (n, nu)) * np.abs(u_free).max()
    ub = np.maximum(ub, lb + 0.05)
    ref = dense_reference(pr, lb, ub)
    status, _, _, u, _ = solve(pr, lb, ub)
    assert status == QP_OK
    np.testing.assert_allclose(u, ref, rtol=0, atol=1e-8 * max(1.0, np.abs(ref).max()))


def cut_problem(seed: int, scale: float = 1.0) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, float]:
    """(problem, lb, ub, spread): a random problem (N = 12, nx = 6, nu = 2) whose box cuts its optimum.

    ``scale`` multiplies x_0 and the linear terms b_k, q_k, r_k (and so the unconstrained optimum and the box
    built around it); the spread is the unconstrained optimum's largest input.
    """
    rng = np.random.default_rng(seed)
    n, nx, nu = 12, 6, 2
    pr = random_problem(rng, n, nx, nu, 1e3)
    for key in ("x0", "bvec", "qvec", "rvec"):
        pr[key] = scale * pr[key]
    _, _, _, u_free, _ = solve(pr, np.full((n, nu), -1e30), np.full((n, nu), 1e30))
    spread = float(np.abs(u_free).max())
    lb = u_free - spread * rng.uniform(-0.3, 1.0, (n, nu))
    ub = lb + spread * rng.uniform(0.2, 1.0, (n, nu))
    return pr, lb, ub, spread


def mehrotra_iterations(
    pr: dict[str, np.ndarray], lb: np.ndarray, ub: np.ndarray, iterations: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[tuple[float, float]]]:
    """(u, z_l, z_u, history) after ``iterations`` Mehrotra predictor-corrector steps on the condensed QP.

    The textbook iteration (Nocedal & Wright, sec. 16.6) on min 0.5 u^T H u + g^T u, lb <= u <= ub, with
    slacks t_l = u - lb, t_u = ub - u: each step solves the whole Newton system in (du, dz_l, dz_u) at once.
    The start is the solver's: the unconstrained optimum moved 5 % of each box inside it, z = 1. ``history``
    holds (mu, residual) after each step: mu = mean(t z) and the start's stationarity residual's remaining
    fraction, prod (1 - alpha) (each Newton step removes the fraction alpha of it).
    """
    h, g = condensed(pr)
    lo, hi = lb.reshape(-1), ub.reshape(-1)
    m = lo.size
    u = np.clip(np.linalg.solve(h, -g), lo + 0.05 * (hi - lo), hi - 0.05 * (hi - lo))
    zl, zu = np.ones(m), np.ones(m)
    eye = np.eye(m)
    history = []
    residual = 1.0

    def newton(target_l: np.ndarray, target_u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        tl, tu = u - lo, hi - u
        kkt = np.block(
            [
                [h, -eye, eye],
                [np.diag(zl), np.diag(tl), np.zeros((m, m))],
                [-np.diag(zu), np.zeros((m, m)), np.diag(tu)],
            ]
        )
        rhs = np.concatenate([-(h @ u + g - zl + zu), target_l - tl * zl, target_u - tu * zu])
        return tuple(np.split(np.linalg.solve(kkt, rhs), 3))  # type: ignore[return-value]

    def longest(alpha: float, du: np.ndarray, dzl: np.ndarray, dzu: np.ndarray) -> float:
        """Largest step <= alpha keeping t_l, t_u, z_l, z_u non-negative."""
        for val, step in ((u - lo, du), (hi - u, -du), (zl, dzl), (zu, dzu)):
            neg = step < 0.0
            if neg.any():
                alpha = min(alpha, float(np.min(-val[neg] / step[neg])))
        return alpha

    for _ in range(iterations):
        tl, tu = u - lo, hi - u
        mu = (tl @ zl + tu @ zu) / (2 * m)
        du, dzl, dzu = newton(np.zeros(m), np.zeros(m))
        a = longest(1.0, du, dzl, dzu)
        mu_aff = ((tl + a * du) @ (zl + a * dzl) + (tu - a * du) @ (zu + a * dzu)) / (2 * m)
        sm = (mu_aff / mu) ** 3 * mu
        du, dzl, dzu = newton(sm - du * dzl, sm + du * dzu)
        a = min(1.0, 0.995 * longest(1.0 / 0.995, du, dzl, dzu))
        u, zl, zu = u + a * du, zl + a * dzl, zu + a * dzu
        residual *= 1.0 - a
        history.append((((u - lo) @ zl + (hi - u) @ zu) / (2 * m), residual))
    return u.reshape(lb.shape), zl.reshape(lb.shape), zu.reshape(lb.shape), history


@pytest.mark.parametrize(("seed", "scale"), [(3, 1.0), (4, 1.0), (4, 1e-3)])
def test_interior_point_iterates_are_the_dense_mehrotra_steps(seed: int, scale: float) -> None:
    """Stopped after 1..4 iterations, the solver returns the dense predictor-corrector iterate or the optimum.

    ``scale`` multiplies the problem's linear terms (x_0, b_k, q_k, r_k) and with them the optimum and the
    box: at 1e-3 mu is below 1 from the start (the centring must act there too).

    At its iteration limit the solver tries the active-set polish on the iterate: it may only be accepted
    when its result is the solution (in the box, multipliers of the right sign); refused, the interior-point
    iterate (strictly inside the box) is returned, with its multipliers. The polish fixes the inputs whose
    multiplier exceeds their slack: it is accepted exactly when that guess is the optimum's active set.
    """
    pr, lb, ub, spread = cut_problem(seed, scale)
    n, nx, nu = pr["b"].shape
    optimum = dense_reference(pr, lb, ub)
    active = (
        np.isclose(optimum, lb, rtol=0, atol=1e-9 * spread),
        np.isclose(optimum, ub, rtol=0, atol=1e-9 * spread),
    )
    refused = []
    for iterations in range(1, 5):
        status, iters, _, u, work = solve(pr, lb, ub, max_iter=iterations)
        assert iters <= iterations
        inside = bool(np.all((u > lb) & (u < ub)))
        u_ref, zl_ref, zu_ref, _ = mehrotra_iterations(pr, lb, ub, iterations)
        at_lower = zl_ref > u_ref - lb
        guess = (at_lower, (zu_ref > ub - u_ref) & ~at_lower)
        right = bool(np.array_equal(guess[0], active[0]) and np.array_equal(guess[1], active[1]))
        assert inside != right or status == QP_OK
        if inside:  # the polish refused: the interior-point iterate, as the dense iteration has it
            assert status == QP_MAX_ITER and iters == iterations
            zl, zu = multipliers(work, n, nx, nu)
            np.testing.assert_allclose(u, u_ref, rtol=0, atol=1e-9 * spread)
            np.testing.assert_allclose(zl, zl_ref, rtol=1e-7, atol=1e-9 * spread)
            np.testing.assert_allclose(zu, zu_ref, rtol=1e-7, atol=1e-9 * spread)
            refused.append(iterations)
        else:  # the polish accepted: the solution itself
            np.testing.assert_allclose(u, optimum, rtol=0, atol=1e-8 * max(1.0, np.abs(optimum).max()))
    assert refused[:1] == [1], "the first iterate's polish must be refused (a wrong active set)"
    # run to the end: it stops at the first iteration where mu and the residual are both down to tol
    status, iters, _, u, _ = solve(pr, lb, ub, tol=1e-8)
    *_, history = mehrotra_iterations(pr, lb, ub, iters + 2)
    assert status == QP_OK
    assert iters == next(k for k, (mu, res) in enumerate(history, 1) if mu <= 1e-8 and res <= 1e-8)
    np.testing.assert_allclose(u, optimum, rtol=0, atol=1e-8 * max(1.0, np.abs(optimum).max()))


def test_a_problem_not_convex_in_u_is_refused_before_any_iteration() -> None:
    rng = np.random.default_rng(4)
    n, nx, nu = 12, 6, 2
    pr = random_problem(rng, n, nx, nu, 1e1)
    pr["r"][5] -= 1e6 * np.eye(nu)  # R_5 + B_5^T P_6 B_5 negative definite
    status, iters, _, _, _ = solve(pr, np.full((n, nu), -1.0), np.full((n, nu), 1.0))
    assert (status, iters) == (QP_NOT_CONVEX, 0)


def test_an_unconstrained_optimum_below_a_lower_bound_alone_is_not_taken() -> None:
    """Only one lower bound cuts the unconstrained optimum off (no upper bound is violated)."""
    rng = np.random.default_rng(12)
    n, nx, nu = 12, 6, 2
    pr = random_problem(rng, n, nx, nu, 1e2)
    big = np.full((n, nu), 1e30)
    _, _, _, u_free, _ = solve(pr, -big, big)
    spread = np.abs(u_free).max()
    lb, ub = u_free - spread, u_free + spread
    lb[3, 1] = u_free[3, 1] + 0.1 * spread
    status, iters, _, u, _ = solve(pr, lb, ub)
    assert status == QP_OK and iters >= 1
    assert u[3, 1] == lb[3, 1]
    ref = dense_reference(pr, lb, ub)
    np.testing.assert_allclose(u, ref, rtol=0, atol=1e-8 * max(1.0, np.abs(ref).max()))


def test_the_stop_waits_for_the_residual_when_mu_is_down_first() -> None:
    """Stop at the first iteration where mu and the residual are both down to tol, mu being down first.

    A problem scaled by 1e-3 (mu starts near 2e-4): at tol = 2e-6 mu is below it an iteration before the
    residual; the dense iteration gives the iteration.
    """
    pr, lb, ub, _ = cut_problem(4, 1e-3)
    tol = 2e-6
    status, iters, _, _, _ = solve(pr, lb, ub, tol=tol)
    *_, history = mehrotra_iterations(pr, lb, ub, iters + 2)
    first_mu = next(k for k, (mu, _) in enumerate(history, 1) if mu <= tol)
    first_both = next(k for k, (mu, res) in enumerate(history, 1) if mu <= tol and res <= tol)
    assert first_mu < first_both, "the residual must decide the stop on this problem"
    assert status == QP_OK and iters == first_both


def dense_polish_refusals(
    pr: dict[str, np.ndarray], lb: np.ndarray, ub: np.ndarray, u: np.ndarray, zl: np.ndarray, zu: np.ndarray
) -> set[str]:
    """Return the checks an active-set polish of (u, z_l, z_u) fails, on the condensed QP (tol = 1e-8).

    The guess: the inputs whose multiplier exceeds their slack, at that bound (the lower one first); the other
    inputs minimise the cost with those fixed. Refused "lower bound" / "upper bound" when an input falls
    outside the box, "lower sign" / "upper sign" when the gradient at an input fixed at its lower bound is
    negative / at its upper bound positive (beyond tol relative to the largest gradient, at least 1).
    """
    tol = 1e-8
    h, g = condensed(pr)
    lo, hi, uf = lb.reshape(-1), ub.reshape(-1), u.reshape(-1)
    at_lower = zl.reshape(-1) > uf - lo
    at_upper = (zu.reshape(-1) > hi - uf) & ~at_lower
    fixed, free = at_lower | at_upper, ~(at_lower | at_upper)
    u2 = np.where(at_lower, lo, hi)
    u2[free] = np.linalg.solve(h[np.ix_(free, free)], -(g[free] + h[np.ix_(free, fixed)] @ u2[fixed]))
    grad = h @ u2 + g
    gscale = max(1.0, np.abs(grad).max())
    checks = {
        "lower bound": np.any(u2 < lo - tol * (hi - lo)),
        "upper bound": np.any(u2 > hi + tol * (hi - lo)),
        "lower sign": np.any(at_lower & (grad < -tol * gscale)),
        "upper sign": np.any(at_upper & (grad > tol * gscale)),
    }
    return {name for name, failed in checks.items() if failed}


@pytest.mark.parametrize(
    ("seed", "scale", "iterations", "refusal"), [(5, 1.0, 2, "lower bound"), (7, 1e-3, 5, "upper sign")]
)
def test_a_polish_refused_by_one_check_alone(seed: int, scale: float, iterations: int, refusal: str) -> None:
    """The guessed active set fails one of the polish's checks alone: the interior-point iterate stays."""
    pr, lb, ub, spread = cut_problem(seed, scale)
    n, nx, nu = pr["b"].shape
    u_ref, zl_ref, zu_ref, _ = mehrotra_iterations(pr, lb, ub, iterations)
    assert dense_polish_refusals(pr, lb, ub, u_ref, zl_ref, zu_ref) == {refusal}
    status, iters, _, u, work = solve(pr, lb, ub, max_iter=iterations)
    assert (status, iters) == (QP_MAX_ITER, iterations)
    assert np.all((u > lb) & (u < ub))
    np.testing.assert_allclose(u, u_ref, rtol=0, atol=1e-9 * spread)
    zl, zu = multipliers(work, n, nx, nu)
    np.testing.assert_allclose(zl, zl_ref, rtol=1e-7, atol=1e-9 * spread)
    np.testing.assert_allclose(zu, zu_ref, rtol=1e-7, atol=1e-9 * spread)


def test_a_full_newton_step_is_taken_whole() -> None:
    """Wide bounds, two cutting the optimum: the second step stays inside the box and is taken whole.

    The dense iteration's residual falls by more than 1e-12 in that step (alpha = 1, not the 0.995 of the
    distance to the boundary); its polish is refused, so the solver stopped there returns the iterate, the
    dense one.
    """
    rng = np.random.default_rng(5)
    n, nx, nu = 12, 6, 2
    pr = random_problem(rng, n, nx, nu, 1e2)
    big = np.full((n, nu), 1e30)
    _, _, _, u_free, _ = solve(pr, -big, big)
    spread = np.abs(u_free).max()
    lb, ub = u_free - 10.0 * spread, u_free + 10.0 * spread
    k, i = rng.integers(n), rng.integers(nu)
    lb[k, i] = u_free[k, i] + 0.1 * spread
    k, i = rng.integers(n), rng.integers(nu)
    ub[k, i] = u_free[k, i] - 0.1 * spread
    u_ref, zl_ref, zu_ref, history = mehrotra_iterations(pr, lb, ub, 2)
    assert history[1][1] < 1e-12 * history[0][1], "the second step must be a full one"
    assert dense_polish_refusals(pr, lb, ub, u_ref, zl_ref, zu_ref)
    status, iters, _, u, _ = solve(pr, lb, ub, max_iter=2)
    assert (status, iters) == (QP_MAX_ITER, 2)
    np.testing.assert_allclose(u, u_ref, rtol=0, atol=1e-9 * spread)


def test_simulate_writes_the_initial_state() -> None:
    """The states of the dynamics from x_0 written into an array of NaN, against the recursion in numpy."""
    rng = np.random.default_rng(16)
    n, nx, nu = 12, 6, 2
    pr = random_problem(rng, n, nx, nu, 1e1)
    u = rng.standard_normal((n, nu))
    x = np.full((n + 1, nx), np.nan)
    _simulate(pr["a"], pr["b"], pr["bvec"], pr["x0"], u, x)
    want = [pr["x0"]]
    for k in range(n):
        want.append(pr["a"][k] @ want[-1] + pr["b"][k] @ u[k] + pr["bvec"][k])
    np.testing.assert_allclose(x, np.array(want), rtol=0, atol=1e-12 * np.abs(want).max())
