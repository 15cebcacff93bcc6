"""Every strict expected failure of a bar has a ceiling, and going past it (or diverging) is a failure."""

from __future__ import annotations

import math
import re

import pytest
import robustness_floors as rf


def _measured_mm(reason: str) -> float:
    return float(re.search(r"max (?:position )?error ([\d.]+) mm", reason).group(1))


@pytest.mark.parametrize(
    ("shortfalls", "ceilings"),
    [
        (rf.MASS_GRID_POSITION_SHORTFALL, rf.MASS_GRID_POSITION_CEILING_M),
        (rf.CLOSED_LOOP_SHORTFALL, rf.CLOSED_LOOP_CEILING_M),
    ],
)
def test_every_known_shortfall_has_a_ceiling_above_its_measured_figure(shortfalls, ceilings) -> None:
    assert sorted(ceilings) == sorted(shortfalls)
    for key, reason in shortfalls.items():
        measured = 1e-3 * _measured_mm(reason)
        assert measured < ceilings[key] <= 1.3 * measured, key


def test_beyond_the_ceiling_is_not_the_assertion_an_expected_failure_accepts() -> None:
    mark = rf.expected_shortfall("known")
    assert mark.kwargs["strict"] is True and mark.kwargs["raises"] is AssertionError
    assert not issubclass(rf.BeyondCeiling, AssertionError)
    rf.check_ceiling("case", 2.0e-3, 2.9e-3, diverged=False)  # within: the bar's assertion decides
    with pytest.raises(rf.BeyondCeiling, match="above the ceiling"):
        rf.check_ceiling("case", 3.0e-3, 2.9e-3, diverged=False)
    for error, diverged in ((1e-3, True), (math.nan, False)):
        with pytest.raises(rf.BeyondCeiling, match="diverged"):
            rf.check_ceiling("case", error, 2.9e-3, diverged=diverged)
