"""NMPC kernels: horizon Jacobian (eq. 23), min-norm step, fallback, Armijo, projection, shift (eq. 18)."""

from __future__ import annotations

import numpy as np
import pytest

from pam_axis.control.flatness import flat_inverse, flat_point
from pam_axis.control.model import NominalModel
from pam_axis.control.nmpc import (
    INFO_ACTIVE,
    INFO_COST0,
    INFO_COST1,
    INFO_ETA,
    INFO_FALLBACK,
    INFO_SIZE,
    JAC_EXACT,
    JAC_FD,
    STAGE_JAC_SIZE,
    LineSearchWork,
    NmpcOptions,
    _cholesky4,
    _free_active,
    _horizon_jacobian_dense,
    chain_jacobian,
    end_cost,
    horizon_jacobian,
    line_search,
    min_norm_step,
    nmpc_iterate,
    nmpc_track_step,
    predict,
    predict_jac,
    stage_jacobians,
    work_size,
)
from pam_axis.control.trajectory import Reference

TS = 0.002
M = 30
W = 1.0 / np.array([1e-3, 1e-2, 1e4, 1e4])
US = np.array([1e3, 1e3])


@pytest.fixture(scope="module")
def model() -> NominalModel:
    return NominalModel.nominal()


def _setup(model, m=M, seed=0):
    rng = np.random.default_rng(seed)
    x0 = np.array([0.05, 0.3, 4.4e5, 3.7e5])
    u = rng.uniform(-300.0, 300.0, (m, 2))
    return x0, u


def _predict(model, x0, u, tau=0.0, project=False):
    m = u.shape[0]
    x = np.empty((m + 1, 4))
    v = np.empty((m, 2))
    lo = np.empty((m, 2))
    hi = np.empty((m, 2))
    predict(model.theta, TS, x0, tau, u, x, v, lo, hi, project)
    return x, v, lo, hi


def test_prediction_is_repeated_euler_steps(model):
    x0, u = _setup(model)
    x, v, _, _ = _predict(model, x0, u, 2.0)
    xs = x0.copy()
    for i in range(M):
        xs = model.step(xs, u[i], 2.0, TS)
    np.testing.assert_allclose(x[-1], xs, rtol=1e-13)
    np.testing.assert_array_equal(v, u)  # exact: without projection the prediction copies the inputs


@pytest.mark.parametrize("mode", [JAC_EXACT, JAC_FD])
def test_horizon_jacobian_matches_finite_differences_of_the_prediction(model, mode):
    x0, u = _setup(model)
    tau = 3.0
    x, _, _, _ = _predict(model, x0, u, tau)
    jac = np.empty((4, 2 * M))
    horizon_jacobian(model.theta, TS, x, u, tau, W, US, jac, mode)
    fd = np.empty((4, 2 * M))
    for i in range(M):
        for c in range(2):
            up, um = u.copy(), u.copy()
            up[i, c] += 1.0
            um[i, c] -= 1.0
            d = (_predict(model, x0, up, tau)[0][-1] - _predict(model, x0, um, tau)[0][-1]) / 2.0
            fd[:, 2 * i + c] = W * d * US[c]
    rtol = 1e-6 if mode == JAC_EXACT else 2e-3
    np.testing.assert_allclose(jac, fd, rtol=rtol, atol=rtol * np.abs(fd).max())


def test_one_evaluation_per_stage_gives_the_bits_of_prediction_and_full_products(model):
    """predict_jac = predict + stage Jacobians, and the structured chain = full 4x4 products, bit for bit."""
    th, m, tau = model.theta, 75, 1.5
    for seed in range(3):
        x0, u = _setup(model, m=m, seed=seed)
        u *= 6.0  # some inputs beyond the valve's bounds: the projection acts
        x, v, lo, hi = _predict(model, x0, u, tau, project=True)
        assert np.any(v != u)
        x2, v2, lo2, hi2 = np.empty_like(x), np.empty_like(v), np.empty_like(lo), np.empty_like(hi)
        ab = np.empty((m, STAGE_JAC_SIZE))
        predict_jac(th, TS, x0, tau, u, x2, v2, lo2, hi2, True, ab)
        for a, b in ((x, x2), (v, v2), (lo, lo2), (hi, hi2)):
            np.testing.assert_array_equal(a, b)
        ab2 = np.empty_like(ab)
        stage_jacobians(th, TS, x, v, tau, ab2)
        np.testing.assert_array_equal(ab, ab2)
        full = np.empty((4, 2 * m))
        _horizon_jacobian_dense(th, TS, x, v, tau, W, US, full, JAC_EXACT)
        jac = np.empty((4, 2 * m))
        assert chain_jacobian(ab, TS, W, US, jac)
        np.testing.assert_array_equal(jac, full)
        horizon_jacobian(th, TS, x, v, tau, W, US, jac, JAC_EXACT)
        np.testing.assert_array_equal(jac, full)


def test_non_finite_stage_jacobians_take_the_full_products(model):
    """A P that is not finite (a skipped inf * 0 would be NaN): the chain says so, the full products run."""
    th, m = model.theta, 20
    x0, u = _setup(model, m=m)
    x, _, _, _ = _predict(model, x0, u)
    x[7, 2] = np.nan  # a NaN pressure inside the prediction
    ab = np.empty((m, STAGE_JAC_SIZE))
    stage_jacobians(th, TS, x, u, 0.0, ab)
    jac = np.empty((4, 2 * m))
    assert not chain_jacobian(ab, TS, W, US, jac)
    full = np.empty((4, 2 * m))
    _horizon_jacobian_dense(th, TS, x, u, 0.0, W, US, full, JAC_EXACT)
    horizon_jacobian(th, TS, x, u, 0.0, W, US, jac, JAC_EXACT)
    np.testing.assert_array_equal(jac, full)  # NaN where the full products give NaN
    assert np.isnan(full[:, 2 * 7]).all() and np.isfinite(full[:, 2 * 8 :]).all()
    big = ab.copy()
    big[:, 1] = 1e200  # P overflows to inf within a few stages
    assert not chain_jacobian(big, TS, W, US, jac)


def test_min_norm_step_is_the_pseudo_inverse(model):
    x0, u = _setup(model)
    x, _, _, _ = _predict(model, x0, u)
    jac = np.empty((4, 2 * M))
    horizon_jacobian(model.theta, TS, x, u, 0.0, W, US, jac, JAC_EXACT)
    e = np.array([0.3, -1.0, 2.0, 0.5])
    du = np.empty(2 * M)
    fallback, cond = min_norm_step(jac, e, du, 1e12)
    assert not fallback and 1.0 <= cond < 1e12
    np.testing.assert_allclose(du, -np.linalg.pinv(jac) @ e, rtol=1e-8, atol=1e-12)


def test_badly_conditioned_s_uses_the_qr_svd_solve():
    """Rank-deficient or badly conditioned S: the QR/SVD fallback gives the exact minimum-norm step J^+ e."""
    rng = np.random.default_rng(3)
    jac = rng.normal(size=(4, 20))
    jac[3] = jac[2]  # rank 3: S singular
    e = np.array([1.0, 0.5, 0.2, 0.2])
    du = np.empty(20)
    fallback, _ = min_norm_step(jac, e, du, 1e12)
    assert fallback
    np.testing.assert_allclose(du, -np.linalg.pinv(jac) @ e, rtol=1e-9, atol=1e-12)
    # the consistent part is solved: J du = -e in the range of J
    np.testing.assert_allclose(jac @ du, -e, atol=1e-10)
    jac2 = rng.normal(size=(4, 20))
    jac2[0] *= 1e-6  # full rank, cond(S) ~ 1e12+: Cholesky is unreliable, QR is not
    fallback, cond = min_norm_step(jac2, e, du, 1e10)
    assert fallback and cond > 1e10
    np.testing.assert_allclose(du, -np.linalg.lstsq(jac2, e, rcond=None)[0], rtol=1e-8)


def test_qr_svd_step_is_scale_free(model):
    """Unweighted SI end error (cond(S) ~ 1e13): the fallback gives the same step as with the weights."""
    x0, u = _setup(model)
    x, _, _, _ = _predict(model, x0, u)
    xd = x[-1] + np.array([2e-3, 0.01, 3e3, -2e3])
    steps, flags = [], []
    for w in (W, np.ones(4)):
        jac = np.empty((4, 2 * M))
        horizon_jacobian(model.theta, TS, x, u, 0.0, w, US, jac, JAC_EXACT)
        e = np.empty(4)
        end_cost(x, xd, w, e)
        du = np.empty(2 * M)
        flags.append(min_norm_step(jac, e, du, 1e12)[0])
        steps.append(du)
    assert flags == [False, True]
    np.testing.assert_allclose(steps[1], steps[0], rtol=1e-6, atol=1e-9 * np.abs(steps[0]).max())


def test_step_is_invariant_to_the_error_weights(model):
    """The minimum-norm step does not depend on the diagonal state weighting (it shapes only Armijo)."""
    x0, u = _setup(model)
    x, _, _, _ = _predict(model, x0, u)
    xd = x[-1] + np.array([2e-3, 0.01, 3e3, -2e3])
    steps = []
    for w in (W, np.array([1.0, 1.0, 1e-5, 1e-5])):
        jac = np.empty((4, 2 * M))
        horizon_jacobian(model.theta, TS, x, u, 0.0, w, US, jac, JAC_EXACT)
        e = np.empty(4)
        end_cost(x, xd, w, e)
        du = np.empty(2 * M)
        min_norm_step(jac, e, du, 1e30)
        steps.append(du)
    np.testing.assert_allclose(steps[0], steps[1], rtol=1e-7, atol=1e-12)


def _iterate(model, x0, u, xd, iterations, project, tau=0.0):
    info = np.zeros(INFO_SIZE)
    work = np.zeros(work_size(u.shape[0]))
    opts = NmpcOptions(TS, W, US, iterations, 6, 1e-4, 1e12, project, JAC_EXACT)
    nmpc_iterate(model.theta, opts, x0, tau, u, xd, work, info)
    return info


def test_newton_iterations_reach_the_end_point(model):
    x0, u = _setup(model)
    x, _, _, _ = _predict(model, x0, u)
    xd = x[-1] + np.array([3e-3, 0.02, 5e3, -4e3])
    info1 = _iterate(model, x0, u.copy(), xd, 1, False)
    assert info1[INFO_COST1] < 0.05 * info1[INFO_COST0]
    assert info1[INFO_ETA] == 1.0  # exact: the full Newton step is taken
    u5 = u.copy()
    info5 = _iterate(model, x0, u5, xd, 4, False)
    assert info5[INFO_COST1] < 1e-8 * info5[INFO_COST0]
    np.testing.assert_allclose(_predict(model, x0, u5)[0][-1], xd, rtol=0, atol=1e-5 * np.abs(xd).max())


def test_armijo_keeps_the_inputs_when_no_step_decreases_the_cost(model):
    x0, u = _setup(model)
    x, _, _, _ = _predict(model, x0, u)
    xd = x[-1] + np.array([3e-3, 0.0, 0.0, 0.0])
    jac = np.empty((4, 2 * M))
    horizon_jacobian(model.theta, TS, x, u, 0.0, W, US, jac, JAC_EXACT)
    e = np.empty(4)
    cost = end_cost(x, xd, W, e)
    du = np.empty(2 * M)
    min_norm_step(jac, e, du, 1e12)
    pair = (M, 2)
    bufs = LineSearchWork(
        np.empty(pair), np.empty(pair), np.empty((M + 1, 4)), np.empty(pair), np.empty(pair), np.empty(4)
    )
    opts = tuple(NmpcOptions(TS, W, US, 1, 6, 1e-4, 1e12, False, JAC_EXACT))
    eta, c, h = line_search(model.theta, opts, x0, 0.0, u, du, xd, cost, tuple(bufs))
    # exact step lengths: eta is 1 halved h times, 0.0 when every halving fails
    assert eta == 1.0 and c <= (1 - 2e-4) * cost and h == 0
    eta, c, h = line_search(model.theta, opts, x0, 0.0, u, -du, xd, cost, tuple(bufs))
    assert eta == 0.0 and c == pytest.approx(cost) and h == 6
    np.testing.assert_array_equal(bufs.v, u)  # exact: the inputs kept as they were
    # the named tuples are accepted as they are (numba types them through Python)
    opts = NmpcOptions(TS, W, US, 1, 2, 1e-4, 1e12, False, JAC_EXACT)
    assert line_search(model.theta, opts, x0, 0.0, u, -du, xd, cost, bufs)[2] == 2


def test_projection_keeps_inputs_inside_the_valve_capacity(model):
    x0 = np.array([0.0, 0.0, 4.0e5, 4.0e5])
    u = np.full((M, 2), [5000.0, -5000.0])  # far beyond what a valve delivers
    x, v, lo, hi = _predict(model, x0, u, project=True)
    assert np.all(v <= hi + 1e-9) and np.all(v >= lo - 1e-9)
    np.testing.assert_array_equal(v, np.column_stack([hi[:, 0], lo[:, 1]]))  # exact: clipped to the bounds
    for i in range(M):  # the bounds are the nominal valve's at the PREDICTED pressure
        assert (lo[i, 0], hi[i, 0]) == pytest.approx(model.input_bounds(x[i, 2]), rel=1e-13)
    # a fast pressure change (3 bar in 60 ms) needs more flow than the valves give: the iterate saturates,
    # stays feasible and still reduces the error
    xd = np.array(flat_point(model.theta, 0.0, 0.0, 0.0, 0.0, 5.5e5, 0.0, 0.0)[:4])
    xd[2] += 1.5e5
    xd[3] -= 1.5e5
    u = np.zeros((M, 2))
    info = _iterate(model, x0, u, xd, 3, True)
    x, v, lo, hi = _predict(model, x0, u, project=True)
    np.testing.assert_array_equal(v, u)  # exact: the iterate is feasible, the projection keeps it
    assert info[INFO_COST1] < info[INFO_COST0]
    assert info[INFO_ACTIVE] > 0
    assert np.any(np.isclose(u, hi) | np.isclose(u, lo))


def test_track_step_applies_the_first_element_and_shifts_in_u_d(model):
    ref = Reference.plan(
        start_m=-0.33, waypoints_m=[0.33], dwell_s=0.5, max_velocity=0.8, max_acceleration=3.0, max_jerk=30.0
    )
    t = np.arange(0.0, ref.duration + 0.2, TS)
    s = ref.sample(t)
    grid = np.column_stack(
        [s[c] for c in ("phi", "phi_dot", "phi_ddot", "phi_dddot", "p_mean", "p_mean_dot")]
    )
    xd, ud = flat_inverse(model.theta, s, 0.0)
    k = 100
    u = ud[k : k + M].copy()
    u_applied = np.empty(2)
    info = np.zeros(INFO_SIZE)
    x0 = xd[k] + np.array([1e-3, 0.0, 0.0, 0.0])
    opts = NmpcOptions(TS, W, US, 1, 6, 1e-4, 1e12, False, JAC_EXACT)
    nmpc_track_step(model.theta, opts, x0, 0.0, u, grid, k, np.zeros(work_size(M)), info, u_applied)
    r = flat_point(model.theta, *grid[k + M], 0.0)
    np.testing.assert_allclose(u[-1], r[4:])
    # replay: v = [u_applied, u[:-1]] is the improved sequence, and it drives the end point onto x_d(t_k +
    # T_P)
    v = np.vstack([u_applied, u[:-1]])
    x_end = _predict(model, x0, v)[0][-1]
    x_old = _predict(model, x0, ud[k : k + M])[0][-1]
    err_new = np.abs(W * (x_end - np.array(r[:4]))).max()
    err_old = np.abs(W * (x_old - np.array(r[:4]))).max()
    assert err_new < 0.03 * err_old  # one Newton step; the rest is the nonlinearity
    assert info[INFO_FALLBACK] == 0


def test_end_cost_is_half_the_squared_weighted_end_error(model):
    """End error W (x_M - x_d) and cost 0.5 |e|^2 (eq. 15), the end point the LAST row of the prediction."""
    x0, u = _setup(model)
    x, _, _, _ = _predict(model, x0, u)
    xd = x[-1] + np.array([2e-3, -0.01, 3e3, -2e3])
    e = np.empty(4)
    cost = end_cost(x, xd, W, e)
    want = W * (x[-1] - xd)
    np.testing.assert_allclose(e, want, rtol=1e-12)
    assert cost == pytest.approx(0.5 * want @ want, rel=1e-12)
    assert cost == pytest.approx(0.5 * (4 + 1 + 0.09 + 0.04), rel=1e-6)


def test_condition_estimate_is_that_of_the_cholesky_diagonal(model):
    """The condition reported is (max L_ii / min L_ii)^2 of S = J J^T = L L^T; beyond ``cond_max``: QR.

    Each row of J scaled up and down in turn, so that each L_ii is the largest and the smallest once.
    """
    x0, u = _setup(model)
    x, _, _, _ = _predict(model, x0, u)
    jac0 = np.empty((4, 2 * M))
    horizon_jacobian(model.theta, TS, x, u, 0.0, W, US, jac0, JAC_EXACT)
    e = np.array([0.3, -1.0, 2.0, 0.5])
    du = np.empty(2 * M)
    largest, smallest = set(), set()
    for row in range(4):
        for scale in (30.0, 1.0 / 30.0):
            jac = jac0.copy()
            jac[row] *= scale
            d = np.diag(np.linalg.cholesky(jac @ jac.T))
            largest.add(int(d.argmax()))
            smallest.add(int(d.argmin()))
            want = (d.max() / d.min()) ** 2
            fallback, cond = min_norm_step(jac, e, du, 1e12)
            assert not fallback and cond == pytest.approx(want, rel=1e-9)
            assert 1.5 < cond <= np.linalg.cond(jac @ jac.T) * (1 + 1e-9)  # a lower bound of cond(S)
            fallback, cond2 = min_norm_step(jac, e, du, 0.99 * want)
            assert fallback and cond2 == cond
            np.testing.assert_allclose(du, -np.linalg.pinv(jac) @ e, rtol=1e-8, atol=1e-12)
    assert largest == smallest == {0, 1, 2, 3}


def test_a_zero_row_of_the_jacobian_takes_the_qr_solve():
    """Every input removed from one state's end error (a zero row of J, S singular with a zero pivot).

    The Cholesky factorisation stops at the pivot that is exactly 0: no division by it, the QR/SVD solve
    gives the minimum-norm step of the other rows.
    """
    rng = np.random.default_rng(5)
    for row in range(4):
        jac = rng.normal(size=(4, 20))
        jac[row] = 0.0
        e = np.array([1.0, 0.5, 0.2, -0.3])
        du = np.empty(20)
        fallback, cond = min_norm_step(jac, e, du, 1e12)
        assert fallback and cond == np.inf
        np.testing.assert_allclose(du, -np.linalg.pinv(jac) @ e, rtol=1e-9, atol=1e-12)


def test_free_active_removes_only_the_inputs_pushed_out_of_their_bounds():
    """An input at its bound (within 1e-9 of the range) whose step points outwards loses its column of J.

    At the lower bound with a negative step, at the upper with a positive one: removed; at a bound with
    the step pointing inwards, or inside the range: kept.
    """
    lo = np.array([[-1000.0, -800.0]] * 6)
    hi = np.array([[1000.0, 900.0]] * 6)
    tol = 1e-9 * (hi - lo)
    u = np.array(
        [
            [lo[0, 0], hi[0, 1]],  # at the lower / upper bound exactly
            [lo[1, 0] + 0.5 * tol[1, 0], hi[1, 1] - 0.5 * tol[1, 1]],  # within the tolerance
            [lo[2, 0] + 2.0 * tol[2, 0], hi[2, 1] - 2.0 * tol[2, 1]],  # just inside
            [lo[3, 0], hi[3, 1]],  # at the bounds, stepping inwards
            [0.0, 10.0],  # inside
            [hi[5, 0], lo[5, 1]],  # at the upper / lower bound exactly
        ]
    )
    du = 0.3 * np.array([-1.0, 1.0, -1.0, 1.0, -1.0, 1.0, 1.0, -1.0, -1.0, 1.0, 1.0, -1.0])
    jac = np.arange(1.0, 49.0).reshape(4, 12)
    removed = [0, 1, 2, 3, 10, 11]
    n = _free_active(u, lo, hi, du, jac)
    assert n == len(removed)
    for k in range(12):
        want = 0.0 if k in removed else np.arange(1.0, 49.0).reshape(4, 12)[:, k]
        np.testing.assert_array_equal(jac[:, k], want)


@pytest.mark.parametrize(("scale", "sigma"), [(6.0, 0.3), (1.9, 0.12)])
def test_armijo_accepts_the_first_halving_with_sufficient_decrease(model, scale, sigma):
    """Steps too long: eta is the first of 1, 1/2, ... with sufficient decrease.

    0.5 |e(u + eta du)|^2 <= (1 - 2 sigma eta) 0.5 |e(u)|^2, each cost from repeated Euler steps. Six
    Newton steps overshoot by far; 1.9 of them leave an end error of about -0.9 e, a cost of about 0.81 of
    the start: above 1 - 2 sigma, below 1 - sigma (the factor 2 of the Gauss-Newton rate decides).
    """
    x0, u = _setup(model)
    x, _, _, _ = _predict(model, x0, u)
    xd = x[-1] + np.array([3e-3, 0.02, 5e3, -4e3])
    jac = np.empty((4, 2 * M))
    horizon_jacobian(model.theta, TS, x, u, 0.0, W, US, jac, JAC_EXACT)
    e = np.empty(4)
    cost = end_cost(x, xd, W, e)
    du = np.empty(2 * M)
    min_norm_step(jac, e, du, 1e12)
    du *= scale

    def cost_at(eta):
        xs = x0.copy()
        for i in range(M):
            xs = model.step(xs, u[i] + eta * du[2 * i : 2 * i + 2] * US, 0.0, TS)
        r = W * (xs - xd)
        return 0.5 * r @ r

    etas = 0.5 ** np.arange(7)
    ok = [cost_at(eta) <= (1.0 - 2.0 * sigma * eta) * cost for eta in etas]
    first = ok.index(True)
    if scale == 6.0:
        assert first >= 2  # eta = 1 and 1/2 overshoot (6 and 3 Newton steps)
    else:
        assert first == 1 and 1.0 - 2.0 * sigma < cost_at(1.0) / cost < 1.0 - sigma
    pair = (M, 2)
    bufs = (np.empty(pair), np.empty(pair), np.empty((M + 1, 4)), np.empty(pair), np.empty(pair), np.empty(4))
    opts = tuple(NmpcOptions(TS, W, US, 1, 6, sigma, 1e12, False, JAC_EXACT))
    eta, c, h = line_search(model.theta, opts, x0, 0.0, u, du, xd, cost, bufs)
    assert (eta, h) == (etas[first], first)
    assert c == pytest.approx(cost_at(eta), rel=1e-9)
    np.testing.assert_allclose(bufs[1], u + eta * du.reshape(M, 2) * US, rtol=1e-13)


def test_without_sufficient_decrease_the_best_candidate_is_taken(model):
    """No halving left (``max_halvings`` 0), sigma 0.5 (a cost of 0 required): eta = 1 is kept, as the best.

    The inputs are u + eta du diag(u_scale), each input by its own scale, and the cost is that of repeated
    Euler steps with them.
    """
    x0, u = _setup(model)
    x, _, _, _ = _predict(model, x0, u)
    xd = x[-1] + np.array([3e-3, 0.02, 5e3, -4e3])
    us = np.array([1e3, 1.7e3])
    jac = np.empty((4, 2 * M))
    horizon_jacobian(model.theta, TS, x, u, 0.0, W, us, jac, JAC_EXACT)
    e = np.empty(4)
    cost = end_cost(x, xd, W, e)
    du = np.empty(2 * M)
    min_norm_step(jac, e, du, 1e12)
    pair = (M, 2)
    bufs = (np.empty(pair), np.empty(pair), np.empty((M + 1, 4)), np.empty(pair), np.empty(pair), np.empty(4))
    opts = tuple(NmpcOptions(TS, W, us, 1, 0, 0.5, 1e12, False, JAC_EXACT))
    eta, c, h = line_search(model.theta, opts, x0, 0.0, u, du, xd, cost, bufs)
    v = u + du.reshape(M, 2) * us
    xs = x0.copy()
    for i in range(M):
        xs = model.step(xs, v[i], 0.0, TS)
    r = W * (xs - xd)
    assert (eta, h) == (1.0, 0) and 0.0 < c < 0.05 * cost
    assert c == pytest.approx(0.5 * r @ r, rel=1e-9)
    np.testing.assert_allclose(bufs[1], v, rtol=1e-13)
    np.testing.assert_allclose(bufs[2][-1], xs, rtol=1e-12)


def test_cholesky_factor_and_its_refusal_of_a_pivot_not_positive():
    """L L^T = S for an SPD S (upper triangle zero); a pivot of 0, -0.5 or -2 anywhere refuses the factor."""
    rng = np.random.default_rng(11)
    a = rng.normal(size=(4, 9))
    s = a @ a.T
    el = np.full((4, 4), np.nan)
    assert _cholesky4(s, el)
    np.testing.assert_allclose(el, np.linalg.cholesky(s), rtol=1e-12, atol=1e-12)
    assert np.all(np.triu(el, 1) == 0.0)
    for pivot in (0.0, -0.5, -2.0):
        for where in range(4):  # the last too, where no later pivot turns NaN
            bad = np.diag([1.0, 2.0, 3.0, 4.0])
            bad[where, where] = pivot
            assert not _cholesky4(bad, np.zeros((4, 4)))


def test_track_step_at_the_end_of_the_reference_holds_its_last_point(model):
    """Within a horizon of the grid's end, x_d(t_k + T_P) is the last grid point (the reference rests)."""
    ref = Reference.plan(
        start_m=-0.33, waypoints_m=[0.0], dwell_s=0.2, max_velocity=0.8, max_acceleration=3.0, max_jerk=30.0
    )
    t = np.arange(0.0, ref.duration, TS)
    s = ref.sample(t)
    grid = np.column_stack(
        [s[c] for c in ("phi", "phi_dot", "phi_ddot", "phi_dddot", "p_mean", "p_mean_dot")]
    )
    n = grid.shape[0]
    last = flat_point(model.theta, *grid[n - 1], 0.0)
    for k in (n - M, n - 5, n - 1):
        u = np.tile(np.array(last[4:]), (M, 1))
        info = np.zeros(INFO_SIZE)
        opts = NmpcOptions(TS, W, US, 1, 6, 1e-4, 1e12, False, JAC_EXACT)
        x0 = np.array(last[:4]) + np.array([1e-3, 0.0, 0.0, 0.0])
        nmpc_track_step(model.theta, opts, x0, 0.0, u, grid, k, np.zeros(work_size(M)), info, np.empty(2))
        np.testing.assert_array_equal(u[-1], last[4:])
