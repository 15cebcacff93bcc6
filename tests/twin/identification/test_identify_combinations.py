"""Combinations of parameters the data determine where they cannot separate them (seeded Monte Carlo).

A linear least-squares problem stands in for the windows: two parameters whose columns are nearly the same
(the carriage's Coulomb friction and the pivot's torque over the lever) are each poorly determined, their sum
well. The combination's interval must be the delta method of the block sandwich plus the halves' spread, cover
the sum's truth at its level, and be far narrower than either member's; a pair the data separate is reported
as separated; a member at a bound makes the pair not separated whatever the correlation.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from pam_axis.twin.identification.combinations import (
    COMBINATIONS,
    averaged_combinations,
    combinations_of,
)
from pam_axis.twin.identification.intervals import intervals
from pam_axis.twin.params import PlantParameters

WINDOWS, STEPS = 60, 20
PATHS = ["friction.carriage_coulomb", "friction.pivot_coulomb"]
LEVER = PlantParameters().mechanics.lever_length
COULOMB = COMBINATIONS[0]


def _problem(rng: np.random.Generator, apart: float):
    """Return r = J x - y, x = (F_C, T_P): the pivot column is the carriage one / l, ``apart`` added."""
    t = np.linspace(0.0, 1.0, STEPS)
    cols = []
    for _ in range(WINDOWS):
        a = np.sign(np.sin(6.0 * t + rng.uniform(0, 6))) + 0.2 * rng.normal(size=STEPS)
        b = a / LEVER + apart * rng.normal(size=STEPS)
        cols.append(np.column_stack([a, b]))
    jac = np.concatenate(cols)
    noise = np.repeat(rng.normal(0.0, 1.0, WINDOWS), STEPS) + 0.3 * rng.normal(0.0, 1.0, WINDOWS * STEPS)
    truth = np.array([20.0, 0.2])
    y = jac @ truth + noise
    x = np.linalg.lstsq(jac, y, rcond=None)[0]
    r = jac @ x - y
    s2 = r @ r / (r.size - 2)
    cov = s2 * np.linalg.inv(jac.T @ jac)
    se = np.sqrt(np.diag(cov))
    corr = cov / np.outer(se, se)
    t_start = np.arange(WINDOWS) * 0.2
    iv = intervals(jac, r, x, se, t_start, np.zeros(WINDOWS, int), block_s=0.2)
    return x, iv, cov, corr, truth


def _combination(x, iv, cov, corr, at_bound=(False, False)):
    (c,) = combinations_of(PATHS, x, iv, cov, corr, PlantParameters(), at_bound, 0.9)
    return c


def test_the_lumped_friction_is_what_the_data_determine() -> None:
    rng = np.random.default_rng(11)
    trials, inside, inside_members = 200, 0, 0
    for k in range(trials):
        x, iv, cov, corr, truth = _problem(rng, apart=0.4)
        c = _combination(x, iv, cov, corr)
        inside += c.lower <= truth[0] + truth[1] / LEVER <= c.upper
        inside_members += bool(np.all((iv.lower <= truth) & (truth <= iv.upper)))
        if k == 0:
            # the delta method on the block sandwich, g = (1, 1/l), and the spread of the halves' sums
            g = np.array([1.0, 1.0 / LEVER])
            block = math.sqrt(g @ iv.block_covariance @ g)
            halves = iv.halves[:, 0] + iv.halves[:, 1] / LEVER
            assert c.value == pytest.approx(x[0] + x[1] / LEVER, rel=1e-12)
            assert c.block == pytest.approx(block, rel=1e-6)
            assert c.white == pytest.approx(math.sqrt(g @ cov @ g), rel=1e-6)
            assert c.halves == pytest.approx(tuple(halves), rel=1e-12)
            assert c.recommended == pytest.approx(
                math.hypot(block, 0.5 * abs(halves[0] - halves[1])), rel=1e-6
            )
            assert not c.separated and c.correlation < -0.9 and "; correlated r = -0.9" in c.why
            # the sum is known to a fraction of what each member is: the members' intervals are wide
            assert c.recommended < 0.3 * iv.recommended[0]
    assert inside / trials >= 0.9, inside
    assert inside_members / trials >= 0.85, inside_members  # wide, but honest too


#: The Coulomb pair as if recordings could separate it where the data are rich enough.
SEPARABLE = dataclasses.replace(COULOMB, inseparable="")


def test_a_pair_the_data_separate_is_reported_as_separated_unless_a_member_is_at_a_bound() -> None:
    x, iv, cov, corr, _ = _problem(np.random.default_rng(5), apart=2.0)
    (c,) = combinations_of(PATHS, x, iv, cov, corr, PlantParameters(), [False, False], 0.9, [SEPARABLE])
    assert abs(c.correlation) < 0.9 and c.separated and c.why == ""
    (c,) = combinations_of(PATHS, x, iv, cov, corr, PlantParameters(), [False, True], 0.9, [SEPARABLE])
    assert not c.separated and c.why == "friction.pivot_coulomb at a bound of its fit range"
    # the carriage's and the pivot's Coulomb friction: never separated, whatever the correlation
    c = _combination(x, iv, cov, corr)
    assert not c.separated and c.why == COULOMB.inseparable and "cos^2(phi)" in c.why


def test_the_ratio_of_force_scale_to_mass_by_the_delta_method() -> None:
    paths = ["muscle.force_scale", "mechanics.carriage_mass", "valve.critical_ratio"]
    x = np.array([1.05, 21.0, 0.3])
    cov = np.array([[0.08**2, 0.99 * 0.08 * 1.6, 0.0], [0.99 * 0.08 * 1.6, 1.6**2, 0.0], [0.0, 0.0, 1e-4]])
    se = np.sqrt(np.diag(cov))
    corr = cov / np.outer(se, se)
    t = np.arange(4) * 1.0
    # intervals of a stand-in fit whose block covariance is cov and whose halves agree
    jac = np.linalg.cholesky(np.linalg.inv(cov)).T
    iv = intervals(jac, np.zeros(3), x, se, t[:1], np.zeros(1, int), 1.0)
    iv = type(iv)(**{**iv.__dict__, "block_covariance": cov, "halves": np.tile(x, (2, 1))})
    (c,) = combinations_of(paths, x, iv, cov, corr, PlantParameters(), [False] * 3, 0.9)
    assert c.name == "force scale per carriage mass" and c.combination.unit == "1/kg"
    g = np.array([1.0 / x[1], -x[0] / x[1] ** 2])
    expected = math.sqrt(g @ cov[:2, :2] @ g)
    assert c.value == pytest.approx(x[0] / x[1], rel=1e-12)
    assert c.recommended == pytest.approx(expected, rel=1e-5)
    assert c.recommended / c.value < 0.2 * min(se[0] / x[0], se[1] / x[1])  # 0.99: the ratio is known
    assert not c.separated and "r = +0.990" in c.why
    # the truth of a plant: its own values
    params = PlantParameters()
    assert c.combination.of(params) == pytest.approx(
        params.muscle.force_scale / params.mechanics.carriage_mass
    )


def test_a_combination_the_structures_disagree_about_gets_the_averaged_interval() -> None:
    x, iv, cov, corr, _ = _problem(np.random.default_rng(2), apart=0.4)
    chosen = _combination(x, iv, cov, corr)
    other = type(chosen)(**{**chosen.__dict__, "value": chosen.value + 3.0})
    w = np.array([0.7, 0.3])
    (avg,) = averaged_combinations([chosen], [[chosen], [other]], w)
    expected = 0.7 * chosen.recommended + 0.3 * math.hypot(chosen.recommended, 3.0)
    assert avg.recommended == pytest.approx(expected, rel=1e-12)
    assert avg.within == chosen.recommended and avg.value == chosen.value
    assert avg.upper - avg.value == pytest.approx(1.959963984540054 * expected, rel=1e-12)
    # a structure without the pair leaves it as it was
    (alone,) = averaged_combinations([chosen], [[chosen], []], w)
    assert alone.recommended == pytest.approx(chosen.recommended, rel=1e-12)


def test_the_report_names_what_is_not_separately_identifiable_and_the_combination() -> None:
    from types import SimpleNamespace

    from pam_axis.scenarios.outputs.identification.dynamics_report import combinations_section

    x, iv, cov, corr, _ = _problem(np.random.default_rng(4), apart=0.4)
    c = _combination(x, iv, cov, corr)
    text = "\n".join(combinations_section(SimpleNamespace(combinations=(c,))))  # type: ignore[arg-type]
    row = next(line for line in text.splitlines() if line.startswith("| lumped Coulomb friction"))
    assert f"| {c.value:.5g} | [{c.lower:.5g}, {c.upper:.5g}] |" in row
    assert (
        f"| {c.correlation:+.3f} | no: {COULOMB.inseparable}; correlated r = {c.correlation:+.3f} | N |"
        in row
    )
    apart = text.split("**Not separately identifiable**", 1)[1]
    assert (
        f"- friction.carriage_coulomb and friction.pivot_coulomb ({COULOMB.inseparable}; correlated" in apart
    )
    assert f"lumped Coulomb friction at the carriage = {c.value:.5g} N, 95 % interval" in apart
    # a separated pair is listed in the table, not as unidentifiable
    x, iv, cov, corr, _ = _problem(np.random.default_rng(5), apart=2.0)
    (c,) = combinations_of(PATHS, x, iv, cov, corr, PlantParameters(), [False, False], 0.9, [SEPARABLE])
    text = "\n".join(combinations_section(SimpleNamespace(combinations=(c,))))  # type: ignore[arg-type]
    assert "| yes | N |" in text and "**Not separately identifiable**" not in text
    assert combinations_section(SimpleNamespace(combinations=())) == []  # type: ignore[arg-type]


def test_the_identified_file_says_which_members_are_not_separately_identified() -> None:
    from types import SimpleNamespace

    from pam_axis.scenarios.outputs.identification.dynamics_report import identified_toml
    from pam_axis.twin.identification.dynamics import fit_parameters

    x, iv, cov, corr, _ = _problem(np.random.default_rng(4), apart=0.4)
    c = _combination(x, iv, cov, corr)
    base = PlantParameters()
    fit = SimpleNamespace(
        parameters=fit_parameters(base, PATHS), paths=PATHS, standard_error=np.sqrt(np.diag(cov)),
        intervals=iv, plant=base, combinations=(c,),
    )  # fmt: skip
    text = identified_toml(fit, ["rec.csv"], "2026-01-01")  # type: ignore[arg-type]
    note = (
        f"; not separately identified: lumped Coulomb friction at the carriage {c.value:.5g} N, "
        f"95 % interval {c.lower:.4g}..{c.upper:.4g} (report.md)"
    )
    lines = [line for line in text.splitlines() if line.startswith(("carriage_coulomb", "pivot_coulomb"))]
    assert len(lines) == 2 and all(note in line for line in lines), lines
    # the member's own standard error stays the last +- of its line (the identified source's form)
    assert all(line.count("+-") == 1 for line in lines), lines
