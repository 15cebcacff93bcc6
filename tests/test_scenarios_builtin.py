"""Every built-in scenario runs headless and writes its files; the full runs (slow) meet the paper's bars.

Fast: each built-in shortened with ``--duration-s`` (to just past its last event, so that the events fire).
Slow: each built-in at full length, with the bars of docs/parameters.md checked where the scenario has one.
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
    MOVING_BAR_M,
    PRESSURE_MOVING_BAR_BAR,
    PRESSURE_STEADY_BAR_BAR,
    STEADY_BAR_M,
)
from pam_axis.scenarios.outputs.metrics import compute_metrics
from pam_axis.scenarios.outputs.results import RUN_FILES, read_timeseries_csv
from pam_axis.scenarios.schema.scenario import builtin_names, load_builtin, load_scenario_file

#: The paper's bars per scenario: max error moving, steady error (m), mean-pressure error moving / at rest
#: (bar); None where no bar applies.
BARS = {
    "nominal": (MOVING_BAR_M, STEADY_BAR_M, PRESSURE_MOVING_BAR_BAR, PRESSURE_STEADY_BAR_BAR),
    "mass_change": (MOVING_BAR_HEAVY_M, STEADY_BAR_M, None, None),
    "mass_25kg": (MOVING_BAR_HEAVY_M, STEADY_BAR_M, None, None),
    "payload_step": (MOVING_BAR_HEAVY_M, STEADY_BAR_M, None, None),
}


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
    assert metrics["max_position_error_m"] < 0.01


@pytest.mark.slow
@pytest.mark.parametrize("name", builtin_names())
def test_builtin_full_length(name, tmp_path):
    out = tmp_path / name
    code = cli.main(["run", name, "--out", str(out)])
    metrics, series = run_files(out)
    for key, value in compute_metrics(series).items():
        assert same(metrics[key], value), key
    # a fault either leaves the loop stable or ends the run with a diagnosis naming the sim time
    if metrics["diverged"]:
        assert code == 1 and metrics["error"].startswith("t = ")
    else:
        assert code == 0 and all(np.all(np.isfinite(series[c])) for c in series)
        resolved = load_scenario_file(out / "scenario.toml")
        assert metrics["sim_time_s"] == pytest.approx(resolved.duration_s)
    bars = BARS.get(name)
    if bars is None:
        return
    moving, steady, p_moving, p_steady = bars
    assert metrics["max_position_error_moving_m"] <= moving
    assert metrics["max_position_error_steady_m"] <= steady
    if p_moving is not None:
        assert metrics["max_mean_pressure_error_moving_bar"] <= p_moving
        assert metrics["max_mean_pressure_error_steady_bar"] <= p_steady


@pytest.mark.slow
def test_payload_step_18_to_25kg_meets_the_mass_change_bars():
    sc = load_builtin("payload_step")
    sc = dataclasses.replace(sc, events=(dataclasses.replace(sc.events[0], value=25.0),))
    res = run_scenario(sc)
    assert not res.diverged
    assert res.metrics["max_position_error_moving_m"] <= MOVING_BAR_HEAVY_M
    assert res.metrics["max_position_error_steady_m"] <= STEADY_BAR_M
