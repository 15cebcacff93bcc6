"""The intervals of a window fit on linear problems whose answer is known (Monte Carlo, seeded).

A linear least-squares problem r = J x - y stands in for the windows: the block sandwich must match the
white-noise covariance when the residuals are white, and cover the truth at its level when they are
correlated within windows (where the Jacobian's covariance does not); the half values are the least-squares
solutions of each half.
"""

from __future__ import annotations

import numpy as np
import pytest

from pam_axis.twin.identification.intervals import (
    block_sandwich,
    half_values,
    intervals,
    model_averaged,
    window_blocks,
    window_halves,
    z_of,
)

WINDOWS, STEPS, P = 60, 20, 2


def _problem(rng: np.random.Generator, correlated: bool):
    t = np.linspace(0.0, 1.0, STEPS)
    jac = np.concatenate([np.column_stack([np.ones(STEPS), t + rng.normal(0, 0.3)]) for _ in range(WINDOWS)])
    if correlated:  # a start error persisting through each window, on top of white noise
        noise = np.repeat(rng.normal(0.0, 1.0, WINDOWS), STEPS) + 0.3 * rng.normal(0.0, 1.0, WINDOWS * STEPS)
    else:
        noise = rng.normal(0.0, 1.0, WINDOWS * STEPS)
    truth = np.array([1.0, -2.0])
    y = jac @ truth + noise
    x = np.linalg.lstsq(jac, y, rcond=None)[0]
    r = jac @ x - y
    s2 = r @ r / (r.size - P)
    white = np.sqrt(np.diag(s2 * np.linalg.inv(jac.T @ jac)))
    return jac, r, x, white, truth


def test_blocks_and_halves_follow_the_recordings() -> None:
    t = np.array([0.0, 0.2, 0.4, 1.0, 1.2, 0.0, 0.2, 0.4])
    src = np.array([0, 0, 0, 0, 0, 1, 1, 1])
    assert window_blocks(t, src, 1.0).tolist() == [0, 0, 0, 1, 1, 2, 2, 2]
    assert window_halves(t, src).tolist() == [0, 0, 1, 1, 1, 0, 1, 1]


def test_half_values_are_the_least_squares_solutions_of_the_halves() -> None:
    rng = np.random.default_rng(1)
    jac, r, x, _, _ = _problem(rng, correlated=False)
    halves = np.repeat(np.arange(WINDOWS) >= WINDOWS // 2, 1).astype(int)
    got = half_values(jac, r, x, WINDOWS, halves)
    y = jac @ x - r
    n = WINDOWS // 2 * STEPS
    for h, rows in ((0, slice(0, n)), (1, slice(n, None))):
        expected = np.linalg.lstsq(jac[rows], y[rows], rcond=None)[0]
        np.testing.assert_allclose(got[h], expected, rtol=1e-9)


def test_the_block_sandwich_covers_correlated_residuals_and_the_jacobian_does_not() -> None:
    rng = np.random.default_rng(7)
    blocks = np.arange(WINDOWS)  # one window a block
    hits = {"white": 0, "block": 0}
    ratio_white_noise = []
    trials = 200
    for _ in range(trials):
        jac, r, x, white, truth = _problem(rng, correlated=True)
        block = np.sqrt(np.diag(block_sandwich(jac, r, WINDOWS, blocks)))
        hits["white"] += int(np.all(np.abs(x - truth) <= 1.96 * white))
        hits["block"] += int(np.all(np.abs(x - truth) <= 1.96 * block))
        jac, r, x, white, truth = _problem(rng, correlated=False)
        ratio_white_noise.append(np.sqrt(np.diag(block_sandwich(jac, r, WINDOWS, blocks))) / white)
    # both parameters inside: about 0.95^2 = 90 % for an honest interval
    assert hits["block"] / trials >= 0.84, hits
    assert hits["white"] / trials <= 0.6, hits
    assert np.mean(ratio_white_noise) == np.clip(np.mean(ratio_white_noise), 0.9, 1.1)


def test_the_recommended_interval_adds_the_halves_spread() -> None:
    rng = np.random.default_rng(3)
    jac, r, x, white, _ = _problem(rng, correlated=True)
    t = np.tile(np.arange(WINDOWS) * 0.2, 1)
    iv = intervals(jac, r, x, white, t, np.zeros(WINDOWS, int), block_s=0.2)
    np.testing.assert_allclose(iv.recommended**2, iv.block**2 + iv.spread**2, rtol=1e-12)
    np.testing.assert_allclose(iv.upper - iv.lower, 2 * 1.959963984540054 * iv.recommended, rtol=1e-12)
    assert iv.blocks == WINDOWS and np.all(iv.recommended > iv.white)


def _sandwich(jac: np.ndarray, r: np.ndarray, windows: int, blocks: np.ndarray) -> np.ndarray:
    """B (sum_c g_c g_c^T) B C / (C - 1), B = (J^T J)^-1, written out: g_c the sum of J_w^T r_w in block c."""
    p = jac.shape[1]
    bread = np.linalg.inv(jac.T @ jac)
    count = blocks.max() + 1
    meat = np.zeros((p, p))
    for c in range(count):
        rows = np.repeat(blocks == c, len(r) // windows)
        g = jac[rows].T @ r[rows]
        meat += np.outer(g, g)
    return bread @ meat @ bread * count / (count - 1)


def test_the_block_sandwich_and_the_intervals_at_a_small_scale() -> None:
    """The sandwich written out, on residuals 1e-4 small (no floor of the standard errors), blocks of 3."""
    rng = np.random.default_rng(11)
    jac, r, x, white, _ = _problem(rng, correlated=True)
    r = 1e-4 * r
    t = np.arange(WINDOWS) * 0.2
    blocks = window_blocks(t, np.zeros(WINDOWS, int), 0.6)
    assert blocks.max() + 1 == WINDOWS // 3
    want = _sandwich(jac, r, WINDOWS, blocks)
    np.testing.assert_allclose(block_sandwich(jac, r, WINDOWS, blocks), want, rtol=1e-10)
    iv = intervals(jac, r, x, white, t, np.zeros(WINDOWS, int), block_s=0.6, level=0.9)
    np.testing.assert_allclose(iv.block, np.sqrt(np.diag(want)), rtol=1e-10)
    assert iv.halves.shape == (2, P)
    np.testing.assert_array_equal(iv.spread, 0.5 * np.abs(iv.halves[0] - iv.halves[1]))
    assert np.all(iv.spread > 0.0)
    np.testing.assert_allclose(iv.upper - x, 1.6448536269514722 * iv.recommended, rtol=1e-12)
    cut = intervals(jac, r, x, white, t, np.zeros(WINDOWS, int), 0.6, 0.9, (x - 1e-9, x + 2e-9))
    np.testing.assert_array_equal(cut.lower, x - 1e-9)
    np.testing.assert_array_equal(cut.upper, x + 2e-9)


def test_a_parameter_the_data_do_not_see_has_an_infinite_variance() -> None:
    """A zero column and two equal columns: those parameters are blind, the others keep their sandwich."""
    rng = np.random.default_rng(12)
    jac, r, _, _, _ = _problem(rng, correlated=True)
    blocks = np.arange(WINDOWS)
    want = _sandwich(jac, r, WINDOWS, blocks)
    zero = block_sandwich(np.column_stack([jac, np.zeros(len(r))]), r, WINDOWS, blocks)
    assert np.isinf(zero[2, 2]) and np.all(np.isfinite(zero[:2, :2]))
    np.testing.assert_allclose(zero[:2, :2], want, rtol=1e-9)
    twin = block_sandwich(np.column_stack([jac, jac[:, 1]]), r, WINDOWS, blocks)
    assert np.isinf(twin[1, 1]) and np.isinf(twin[2, 2]) and np.isfinite(twin[0, 0])


def test_the_model_average_renormalises_over_the_structures_that_fit_a_parameter() -> None:
    rng = np.random.default_rng(13)
    jac, r, x, white, _ = _problem(rng, correlated=True)
    t = np.arange(WINDOWS) * 0.2
    own = intervals(jac, r, x, white, t, np.zeros(WINDOWS, int), block_s=0.6)
    se = own.recommended
    other = (x + np.array([3.0, 1.0]) * se, 2.0 * se)
    lacking = (np.array([x[0] - 5.0 * se[0], np.nan]), np.array([se[0], np.nan]))
    weights = np.array([0.5, 0.3, 0.2])
    avg = model_averaged(own, x, [(x, se), other, lacking], weights, (x - 1.5 * se, x + 100.0 * se))
    # Buckland et al. (1997) over the structures fitting each parameter, their weights renormalised
    w1 = np.array([0.5, 0.3]) / 0.8
    want = np.array(
        [
            0.5 * se[0] + 0.3 * np.hypot(2.0 * se[0], 3.0 * se[0]) + 0.2 * np.hypot(se[0], 5.0 * se[0]),
            w1[0] * se[1] + w1[1] * np.hypot(2.0 * se[1], 1.0 * se[1]),
        ]
    )
    np.testing.assert_allclose(avg.recommended, want, rtol=1e-12)
    np.testing.assert_array_equal(avg.lower, x - 1.5 * se)  # cut by the bounds
    np.testing.assert_allclose(avg.upper, x + 1.959963984540054 * want, rtol=1e-12)
    assert avg.structures == 3
    free = model_averaged(own, x, [(x, se), other, lacking], weights)  # no bounds: symmetric about x
    np.testing.assert_allclose(x - free.lower, 1.959963984540054 * want, rtol=1e-12)
    np.testing.assert_allclose(free.upper - x, 1.959963984540054 * want, rtol=1e-12)


def test_z_of_accepts_only_levels_strictly_between_0_and_1() -> None:
    assert z_of(0.95) == pytest.approx(1.959963984540054, rel=1e-12)
    for level in (0.0, -0.5, 1.0, 1.5):
        with pytest.raises(ValueError, match="must lie in"):
            z_of(level)


def test_halves_are_taken_within_each_recording_alone() -> None:
    """A recording that ends before the other starts: the halves of each counted over its own windows."""
    t = np.array([0.0, 1.0, 2.0, 3.0, 10.0, 11.0])
    src = np.array([0, 0, 0, 0, 1, 1])
    assert window_halves(t, src).tolist() == [0, 0, 1, 1, 0, 1]


def test_a_column_of_unit_norm_is_seen() -> None:
    """A Jacobian column of a norm of exactly 1 keeps its finite sandwich."""
    rng = np.random.default_rng(14)
    jac, r, _, _, _ = _problem(rng, correlated=True)
    # +-1/32 on the first 1024 rows (the signs of the slope's column), 0 after: squares sum exactly to 1
    col = np.where(np.arange(len(r)) < 1024, np.where(jac[:, 1] > jac[:, 1].mean(), 1.0, -1.0) / 32.0, 0.0)
    jac = np.column_stack([jac[:, 0], col])
    assert np.linalg.norm(jac, axis=0)[1] == 1.0
    blocks = np.arange(WINDOWS)
    got = block_sandwich(jac, r, WINDOWS, blocks)
    assert np.all(np.isfinite(got))
    np.testing.assert_allclose(got, _sandwich(jac, r, WINDOWS, blocks), rtol=1e-9)


def test_the_small_sample_factor_with_one_and_two_blocks() -> None:
    """Two blocks: B (g_1 g_1^T + g_2 g_2^T) B times 2 / (2 - 1); one block: B g g^T B (a factor of 1)."""
    rng = np.random.default_rng(15)
    jac, r, _, _, _ = _problem(rng, correlated=True)
    r = r + 0.1 * rng.normal(0.0, 1.0, r.size)  # not the least-squares residuals: J^T r is not 0
    bread = np.linalg.inv(jac.T @ jac)
    half = WINDOWS // 2 * STEPS
    g1, g2 = jac[:half].T @ r[:half], jac[half:].T @ r[half:]
    two = bread @ (np.outer(g1, g1) + np.outer(g2, g2)) @ bread * 2.0
    blocks = (np.arange(WINDOWS) >= WINDOWS // 2).astype(int)
    np.testing.assert_allclose(block_sandwich(jac, r, WINDOWS, blocks), two, rtol=1e-9)
    g = jac.T @ r
    one = bread @ np.outer(g, g) @ bread
    np.testing.assert_allclose(block_sandwich(jac, r, WINDOWS, np.zeros(WINDOWS, int)), one, rtol=1e-9)
