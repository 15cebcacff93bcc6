"""Carriage mass changes with the same controller (its model keeps 18 kg): the paper's robustness case.

18 -> 43 kg (the paper's +25 kg, Fig. 7) and 18 -> 25 kg, each before the start and as a payload step in the
middle of the run (at rest, and while the carriage moves at full speed). Bars (paper section 6, issue 3):
max position error while moving <= 6 mm at 43 kg and <= 2 mm at 25 kg (the nominal bar: 25 kg is held to it),
steady state <= 0.3 mm, mean-pressure error <= 1.1 bar moving and <= 0.1 bar at rest.
"""

from __future__ import annotations

import dataclasses

import pytest

from pam_axis.scenarios.closed_loop.runner import RunResult, run_scenario
from pam_axis.scenarios.outputs.bars import (
    PRESSURE_MOVING_BAR_BAR,
    PRESSURE_STEADY_BAR_BAR,
    STEADY_BAR_M,
    moving_bar_m,
)
from pam_axis.scenarios.schema.scenario import load_builtin

#: A time at which the carriage moves at its peak speed (0.8 m/s) in the third stroke of the built-in
#: strokes, s.
AT_SPEED_S = 5.75


def check_bars(result: RunResult, mass_kg: float) -> None:
    m = result.metrics
    assert not result.diverged, result.error
    assert m["max_position_error_moving_m"] <= moving_bar_m(mass_kg)
    assert m["max_position_error_steady_m"] <= STEADY_BAR_M
    assert m["max_mean_pressure_error_moving_bar"] <= PRESSURE_MOVING_BAR_BAR
    assert m["max_mean_pressure_error_steady_bar"] <= PRESSURE_STEADY_BAR_BAR


def payload_step(mass_kg: float, time_s: float | None = None):
    base = load_builtin("payload_step")
    (event,) = base.events
    assert event.action == "carriage_mass_kg" and base.plant.carriage_mass_kg == 18.0
    moved = dataclasses.replace(event, value=mass_kg, time_s=event.time_s if time_s is None else time_s)
    return base.replace(events=(moved,))


@pytest.mark.slow
@pytest.mark.parametrize(("name", "mass_kg"), [("mass_change", 43.0), ("mass_25kg", 25.0)])
def test_heavier_carriage_from_the_start_meets_the_bars(name: str, mass_kg: float) -> None:
    scenario = load_builtin(name)
    assert scenario.plant.carriage_mass_kg == mass_kg
    result = run_scenario(scenario)
    assert result.plant.mechanics.carriage_mass == mass_kg
    check_bars(result, mass_kg)


@pytest.mark.slow
@pytest.mark.parametrize("mass_kg", [43.0, 25.0])
@pytest.mark.parametrize("when", ["at rest", "at full speed"])
def test_payload_step_mid_run_meets_the_bars(mass_kg: float, when: str) -> None:
    scenario = payload_step(mass_kg, None if when == "at rest" else AT_SPEED_S)
    result = run_scenario(scenario)
    started = [text for t, text in result.events if text.startswith("start carriage_mass_kg")]
    assert started, "the payload step must have happened"
    check_bars(result, mass_kg)


@pytest.mark.slow
def test_the_heavier_carriage_is_felt_and_the_step_counts() -> None:
    """The mass change reaches the closed loop: the 43 kg runs track clearly worse than the 18 kg run."""
    nominal = run_scenario(load_builtin("nominal")).metrics["max_position_error_moving_m"]
    heavy = run_scenario(load_builtin("mass_change")).metrics["max_position_error_moving_m"]
    stepped = run_scenario(payload_step(43.0)).metrics["max_position_error_moving_m"]
    assert heavy > 2.0 * nominal
    assert stepped > 2.0 * nominal
