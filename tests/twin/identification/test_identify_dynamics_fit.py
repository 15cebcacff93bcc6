"""``identify dynamics`` in the fast suite: a few windows of the example rig, three parameters, to the truth.

The first 3 s of ``examples/rig/rec.csv`` (7 windows of 0.2 s every 0.4 s), the fit of the sonic conductance,
the carriage mass and the viscous friction from the defaults, every other value at the rig's truth
(``examples/rig/rig.toml``). Each must come within 2 % of the truth (measured: 0.06 % or better); the starts
are 14 %, 25 % and 50 % off, so a fit that stays where it started, or stops half way, fails.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from pam_axis.twin.identification.dynamics import DynamicsSettings, identify_dynamics
from pam_axis.twin.param_files import apply_tables, get_value, load_parameter_file
from pam_axis.twin.params import PlantParameters
from pam_axis.twin.recording import read_recording

RIG = Path(__file__).resolve().parents[3] / "examples" / "rig"
FIT = ("valve.sonic_conductance", "mechanics.carriage_mass", "friction.carriage_viscous")
TOLERANCE = 0.02
ROWS = 1500  # 3 s at 2 ms


@pytest.fixture(scope="module")
def fitted():
    truth = load_parameter_file(RIG / "rig.toml")
    rec = read_recording(RIG / "rec.csv")
    rec = dataclasses.replace(
        rec, **{f.name: getattr(rec, f.name)[:ROWS] for f in dataclasses.fields(rec) if f.name != "source"}
    )
    starts: dict[str, dict[str, float]] = {}
    for path in FIT:
        table, _, key = path.partition(".")
        starts.setdefault(table, {})[key] = get_value(PlantParameters(), path)
    base = apply_tables(truth, starts)
    return truth, identify_dynamics([rec], base, FIT, DynamicsSettings(stride_s=0.4))


def test_the_fit_moves_each_parameter_to_the_truth(fitted) -> None:
    truth, fit = fitted
    assert fit.windows == 7
    for parameter, value in zip(fit.parameters, fit.value, strict=True):
        true = get_value(truth, parameter.path)
        start_error = abs(parameter.start - true) / true
        assert start_error > 5 * TOLERANCE, parameter.path  # staying at the start cannot pass
        assert abs(value - true) / true <= TOLERANCE, (parameter.path, value, true)
    assert [p.path for p in fit.parameters] == list(FIT)
    assert get_value(fit.plant, "mechanics.carriage_mass") == pytest.approx(fit.value[1])


def test_the_identified_set_explains_the_windows_far_better(fitted) -> None:
    _, fit = fitted
    assert fit.start_errors.scaled_rms > 10.0 * fit.final_errors.scaled_rms
    assert fit.start_errors.position_rms_m > 10.0 * fit.final_errors.position_rms_m
