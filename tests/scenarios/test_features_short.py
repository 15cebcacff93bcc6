"""Every feature a user runs, in a cheap form for the fast suite (CI's Python 3.13 and lowest-bounds runs).

Short or single runs of what the slow tests check at length: the RTI controller's closed loop, the paper's
bars on the first stroke of the nominal scenario, the online mass estimate at 43 kg from the start, after a
payload step and under sensor faults, and the native physics against the Python reference over a whole
(short) run. Each run takes a few seconds; the bounds are the slow tests' where the short run reaches them,
with the measured figures in the docstrings.
"""

from __future__ import annotations

import numpy as np

from pam_axis.scenarios.closed_loop.loop import COLUMNS
from pam_axis.scenarios.closed_loop.runner import run_scenario
from pam_axis.scenarios.outputs.bars import (
    PRESSURE_MOVING_BAR_BAR,
    PRESSURE_STEADY_BAR_BAR,
    STEADY_BAR_M,
    moving_bar_m,
)
from pam_axis.scenarios.schema.scenario import load_builtin
from pam_axis.twin.actuators import callbacks


def _run(name: str, duration_s: float | None = None, physics: str | None = None, **overrides):
    sc = load_builtin(name).with_overrides(duration_s=duration_s, **overrides)
    return run_scenario(sc) if physics is None else run_scenario(sc, physics=physics)


def _first_stop(t: np.ndarray, z_ref: np.ndarray) -> float:
    """Time at which the reference first comes to rest after moving, s."""
    moving = np.abs(np.diff(z_ref)) > 1e-9
    k0 = int(np.argmax(moving))
    return float(t[k0 + int(np.argmax(~moving[k0:])) + 1])


def test_paper_bars_on_the_first_stroke_and_dwell_of_nominal() -> None:
    """Nominal, 3 s (one stroke, one dwell): every paper bar (measured 0.40 / 0.11 mm, 0.16 / 0.026 bar)."""
    r = _run("nominal", 3.0)
    m = r.metrics
    assert not r.diverged and m["samples_steady"] >= 400
    assert m["max_position_error_m"] <= moving_bar_m(18.0)
    assert m["max_position_error_steady_m"] <= STEADY_BAR_M
    assert m["max_mean_pressure_error_moving_bar"] <= PRESSURE_MOVING_BAR_BAR
    assert m["max_mean_pressure_error_steady_bar"] <= PRESSURE_STEADY_BAR_BAR


def test_rti_closed_loop_on_the_first_stroke_of_nominal() -> None:
    """The RTI method, 3 s of nominal: well inside the paper's bars (measured 0.144 / 0.007 mm)."""
    r = _run("nominal", 3.0, method="rti")
    m = r.metrics
    assert not r.diverged
    assert m["max_position_error_moving_m"] <= 0.2e-3
    assert m["max_position_error_steady_m"] <= 0.02e-3
    assert m["controller_stats"]["qp_iteration_limit_hits"] == 0


def test_mass_estimate_of_a_43_kg_carriage_on_the_first_stroke() -> None:
    """43 kg (18 kg in the model), 3 s: within 5 % of 43 kg from the first stop on (measured: 43.5 kg)."""
    r = _run("mass_change", 3.0, mass_estimation=True)
    s = r.series
    t, mh = s["t_s"], s["carriage_mass_hat_kg"]
    assert r.plant.mechanics.carriage_mass == 43.0
    assert np.all(np.abs(mh[t >= _first_stop(t, s["z_ref_m"])] - 43.0) <= 0.05 * 43.0)
    assert r.metrics["max_position_error_moving_m"] <= 1.0e-3  # measured 0.65 mm (3.49 without the estimate)
    assert r.metrics["max_position_error_steady_m"] <= 0.15e-3


def test_mass_estimate_follows_a_payload_step() -> None:
    """18 -> 43 kg at rest (4.5 s), run to 1.5 s after the next move starts (5.38 s): 18 before, 43 after."""
    r = _run("payload_step", 7.0, mass_estimation=True)
    s = r.series
    t, mh, zr = s["t_s"], s["carriage_mass_hat_kg"], s["z_ref_m"]
    before = t < 4.5
    assert np.all(np.abs(mh[before & (t >= _first_stop(t, zr))] - 18.0) <= 0.05 * 18.0)
    moving = np.r_[False, np.abs(np.diff(zr)) > 1e-9]
    t_move = t[np.nonzero(moving & (t > 4.5))[0][0]]
    assert t_move + 1.5 <= t[-1]
    assert np.all(np.abs(mh[t >= t_move + 1.5] - 43.0) <= 0.05 * 43.0)


def test_mass_estimate_holds_through_the_sensor_faults() -> None:
    """All of sensor_faults (8 s): offset, frozen sensor, encoder glitch; 18 kg kept within 5 %."""
    r = _run("sensor_faults", mass_estimation=True)
    s = r.series
    t, mh = s["t_s"], s["carriage_mass_hat_kg"]
    assert not r.diverged
    assert sum(text.startswith("start") for _, text in r.events) == 3
    assert np.all(np.abs(mh[t >= 2.0] - 18.0) <= 0.05 * 18.0)


def test_native_physics_equals_python_over_a_short_whole_run() -> None:
    """1 s of the closed loop (start, acceleration, cruise), python vs native: every column to 1e-9."""
    runs = {physics: _run("nominal", 1.0, physics=physics) for physics in callbacks.PHYSICS}
    assert sorted(runs) == ["native", "python"]
    ref, mine = runs["python"].series, runs["native"].series
    assert np.ptp(ref["z_m"]) > 0.1  # the carriage has moved
    for column in COLUMNS:
        if column == "nmpc_time_s":  # wall time of the NMPC step, not a simulated quantity
            continue
        assert mine[column].shape == ref[column].shape
        scale = np.max(np.abs(ref[column]))
        np.testing.assert_allclose(mine[column], ref[column], rtol=1e-9, atol=1e-9 * scale, err_msg=column)
