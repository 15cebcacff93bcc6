"""The intervals of a window fit on linear problems whose answer is known (Monte Carlo, seeded).

A linear least-squares problem r = J x - y stands in for the windows: the block sandwich must match the
white-noise covariance when the residuals are white, and cover the truth at its level when they are
correlated within windows (where the Jacobian's covariance does not); the half values are the least-squares
solutions of each half.
"""

from __future__ import annotations

import numpy as np

from pam_axis.twin.identification.intervals import (
    block_sandwich,
    half_values,
    intervals,
    window_blocks,
    window_halves,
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
