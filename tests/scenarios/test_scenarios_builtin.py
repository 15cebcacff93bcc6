"""Every built-in scenario runs headless and writes its files; the full runs (slow) meet the paper's bars.

Fast: each built-in shortened with ``--duration-s`` (to just past its last event, so that the events fire).
Slow: each built-in at full length: it must finish (a diverged run fails the test), and the bars of
docs/parameters.md hold where the scenario is one of the paper's cases.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os

import numpy as np
import pytest

from pam_axis.scenarios.cli import main as cli
from pam_axis.scenarios.closed_loop.runner import run_scenario
from pam_axis.scenarios.outputs.bars import (
    MOVING_BAR_HEAVY_M,
    PRESSURE_MOVING_BAR_BAR,
    PRESSURE_STEADY_BAR_BAR,
    STEADY_BAR_M,
    moving_bar_m,
)
from pam_axis.scenarios.outputs.metrics import compute_metrics
from pam_axis.scenarios.outputs.results import RUN_FILES, read_timeseries_csv
from pam_axis.scenarios.schema.scenario import builtin_names, load_builtin, load_scenario_file

#: Built-ins the paper's bars apply to (docs/parameters.md section 11), with the carriage mass whose
#: position bar applies (:func:`moving_bar_m`: 2 mm below 43 kg, 6 mm from 43 kg; the payload step moves
#: 43 kg after it).
#: The other built-ins are fault scenarios: they must finish, but no bar of the paper covers them.
PAPER_CASES = {
    "nominal": 18.0,
    "measured_force_map": 18.0,
    "sine": 18.0,
    "pressure_move": 18.0,
    "mass_25kg": 25.0,
    "mass_change": 43.0,
    "payload_step": 43.0,
}
FAULT_CASES = ("sensor_faults", "supply_drop", "valve_stuck")
#: Experiments (the recording for ``identify dynamics``), with their carriage mass: they must finish at full
#: length (no bar of the paper covers their excitation); shortened (the first stroke) the paper's bar holds.
EXPERIMENT_CASES = {"identification": 18.0}
#: Bound on the max position error of a fault scenario shortened to just past its last event: 3x the measured
#: value (sensor_faults 1.38 mm, supply_drop and valve_stuck 0.43 mm). The paper's cases keep the paper's bar.
SHORT_FAULT_BOUND_M = {"sensor_faults": 4.0e-3, "supply_drop": 1.3e-3, "valve_stuck": 1.3e-3}
#: Fault scenarios expected to end diverged, each with the reason; none today (every built-in finishes).
EXPECTED_DIVERGENCE: dict[str, str] = {}


def test_every_builtin_is_a_paper_case_or_a_named_fault() -> None:
    assert sorted(builtin_names()) == sorted([*PAPER_CASES, *FAULT_CASES, *EXPERIMENT_CASES])
    assert set(EXPECTED_DIVERGENCE) <= set(FAULT_CASES)


def short_duration(name: str) -> float:
    sc = load_builtin(name)
    last = max((ev.time_s for ev in sc.events), default=0.0)
    return round(last + 0.3, 3) if sc.events else 0.6


def run_files(out) -> tuple[dict, dict]:
    assert sorted(os.listdir(out)) == sorted(RUN_FILES)
    metrics = json.loads((out / "metrics.json").read_text())
    series = read_timeseries_csv(out / "timeseries.csv")
    return metrics, series


def same(a, b) -> bool:
    """Equal, with JSON null standing for NaN."""
    if a is None or (isinstance(a, float) and math.isnan(a)):
        return b is None or (isinstance(b, float) and math.isnan(b))
    return a == b


@pytest.mark.parametrize("name", builtin_names())
def test_builtin_runs_shortened(name, tmp_path):
    duration = short_duration(name)
    out = tmp_path / name
    assert cli.main(["run", name, "--duration-s", str(duration), "--out", str(out)]) == 0
    metrics, series = run_files(out)
    assert len(series["t_s"]) == round(duration / 0.002)
    assert metrics["diverged"] is False and np.all(np.isfinite(series["z_m"]))
    for key, value in compute_metrics(series).items():
        assert same(metrics[key], value), key
    sc = load_builtin(name)
    assert len(metrics["events"]) >= len(sc.events)  # every event fired
    if name in FAULT_CASES:
        bound = SHORT_FAULT_BOUND_M[name]
    else:
        bound = moving_bar_m({**PAPER_CASES, **EXPERIMENT_CASES}[name])
    assert metrics["max_position_error_m"] <= bound


def _full_length_param(name: str):
    if name in EXPECTED_DIVERGENCE:
        return pytest.param(name, marks=pytest.mark.xfail(strict=True, reason=EXPECTED_DIVERGENCE[name]))
    return name


@pytest.mark.slow
@pytest.mark.parametrize("name", [_full_length_param(n) for n in builtin_names()])
def test_builtin_full_length(name, tmp_path):
    """Every built-in runs to its end (a diverged run fails), and the paper's cases meet the paper's bars."""
    out = tmp_path / name
    code = cli.main(["run", name, "--out", str(out)])
    metrics, series = run_files(out)
    for key, value in compute_metrics(series).items():
        assert same(metrics[key], value), key
    assert not metrics["diverged"], metrics["error"]
    assert code == 0 and all(np.all(np.isfinite(series[c])) for c in series)
    resolved = load_scenario_file(out / "scenario.toml")
    assert metrics["sim_time_s"] == pytest.approx(resolved.duration_s)
    assert len(series["t_s"]) == round(resolved.duration_s / resolved.controller.sample_time_s)
    if name not in PAPER_CASES:
        return
    bar = moving_bar_m(PAPER_CASES[name])
    # the paper's maximum error bounds the whole run, the settling 0.5 s after each arrival included
    assert metrics["max_position_error_m"] <= bar
    assert metrics["max_position_error_moving_m"] <= bar
    assert metrics["max_position_error_steady_m"] <= STEADY_BAR_M
    assert metrics["max_mean_pressure_error_moving_bar"] <= PRESSURE_MOVING_BAR_BAR
    assert metrics["max_mean_pressure_error_steady_bar"] <= PRESSURE_STEADY_BAR_BAR


@pytest.mark.slow
def test_payload_step_18_to_25kg_meets_the_mass_change_bars():
    sc = load_builtin("payload_step")
    sc = dataclasses.replace(sc, events=(dataclasses.replace(sc.events[0], value=25.0),))
    res = run_scenario(sc)
    assert not res.diverged
    assert res.metrics["max_position_error_moving_m"] <= MOVING_BAR_HEAVY_M
    assert res.metrics["max_position_error_steady_m"] <= STEADY_BAR_M
