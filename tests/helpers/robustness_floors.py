"""The robustness figures the controller reaches today: floors that the tests hold it to.

These floors RISE as the controller improves and NEVER FALL. When a change lifts a figure, raise the floor
here to the new value (re-measure: the runs are reproducible from the seeds in the sweep specs). A change that
lowers a figure is a regression of the controller, not a reason to lower a floor.

Measured with ``scenarios/builtin/sweeps/monte_carlo.toml`` (64 samples, seed 2026, nominal scenario at full
length) and ``mass_grid.toml`` (seed 0).
"""

from __future__ import annotations

import math

import pytest

#: Monte Carlo: samples (of 64) that pass, per bar title of :data:`pam_axis.scenarios.sweeps.summary.BARS`
#: and ``"all"`` (every bar met). Measured: all 37, position moving 37, position steady 64, mean pressure
#: moving 63, mean pressure steady 64.
MONTE_CARLO_PASSED = {
    "all": 37,
    "position error, moving": 37,
    "position error, steady": 64,
    "mean-pressure error, moving": 63,
    "mean-pressure error, steady": 64,
}

#: Monte Carlo: samples (of 64) whose overall max position error (settling after each arrival included) is
#: within the moving bar of their carriage mass. Measured: 37.
MONTE_CARLO_OVERALL_WITHIN_BAR = 37

#: Mass grid: carriage masses (kg) at which the moving-position bar (2 mm below 43 kg) is not met today, with
#: the measured max error. Each is a strict expected failure: when the controller meets the bar there, the
#: test turns red until the mass is removed from here.
MASS_GRID_POSITION_SHORTFALL = {
    35.0: "max position error 2.32 mm at 35 kg against the 2 mm bar below 43 kg (controller model: 18 kg)",
    40.0: "max position error 3.05 mm at 40 kg against the 2 mm bar below 43 kg (controller model: 18 kg)",
}

#: Closed-loop cases of ``tests/scenarios/test_closed_loop.py`` that miss the paper's bars today, with the
#: measured
#: figures: strict expected failures, to be removed from here when the controller meets the bar.
CLOSED_LOOP_SHORTFALL = {
    "second_trajectory_43kg": (
        "43 kg on the second trajectory: the 0.28 m stroke from rest at z = -0.05 m to -0.33 m saturates "
        "both valves (1 / 7 bar) while accelerating; max error 63.4 mm (bar 6 mm), 43.4 mm 0.5 s after "
        "arrival"
    ),
}

#: Ceilings of the strict expected failures above: the worst each may get and still count as the known
#: shortfall (about 25 % above the measured figure, m). Worse than that, or diverged, it is a regression: the
#: test fails (:class:`BeyondCeiling` is not the AssertionError the expected failure accepts).
MASS_GRID_POSITION_CEILING_M = {35.0: 2.9e-3, 40.0: 3.8e-3}
CLOSED_LOOP_CEILING_M = {"second_trajectory_43kg": 80e-3}


class BeyondCeiling(Exception):
    """A known shortfall got worse than its ceiling, or the run diverged: a failure, never an expected one."""


def expected_shortfall(reason: str) -> pytest.MarkDecorator:
    """Mark a strict expected failure of a bar that only an ``AssertionError`` (the bar itself) satisfies."""
    return pytest.mark.xfail(strict=True, raises=AssertionError, reason=reason)


def check_ceiling(what: str, error_m: float, ceiling_m: float, diverged: bool) -> None:
    """Raise :class:`BeyondCeiling` if a known shortfall diverged or its error exceeds its ceiling."""
    if diverged or not math.isfinite(error_m):
        raise BeyondCeiling(f"{what}: the run diverged (a known shortfall must still run to its end)")
    if error_m > ceiling_m:
        raise BeyondCeiling(
            f"{what}: max position error {1e3 * error_m:.3g} mm above the ceiling of the known shortfall "
            f"({1e3 * ceiling_m:.3g} mm): a regression"
        )
