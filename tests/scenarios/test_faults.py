"""Faults as scenario events: the controller stays stable, or the run ends with a clear diagnosis.

"Stable" means: the run completes every sample, every recorded value is finite, the valve voltages stay in
0..10 V, and once a transient fault is over the carriage settles back onto its reference (final rest
within the steady bar of 0.3 mm). A permanent fault that falsifies a measurement moves the true state by
exactly what the controller cannot see (an encoder jump, a pressure-sensor offset). "Diagnosed" means: the
run ends early with ``diverged`` and a message that names the sim time, and what was recorded is finite.
Nothing hangs (the loop has a fixed number of samples) and nothing produces NaN silently.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from pam_axis.scenarios.closed_loop.loop import LoopHooks, simulate
from pam_axis.scenarios.closed_loop.runner import RunResult, prepare, run_scenario
from pam_axis.scenarios.outputs.bars import (
    MOVING_BAR_M,
    PRESSURE_MOVING_BAR_BAR,
    PRESSURE_STEADY_BAR_BAR,
    STEADY_BAR_M,
)
from pam_axis.scenarios.outputs.metrics import SampleClass, classify_samples
from pam_axis.scenarios.schema.scenario import Event, Scenario, load_builtin
from pam_axis.twin.params import BAR
from pam_axis.twin.readings import SensorReading

pytestmark = pytest.mark.slow

#: In the nominal strokes the second move runs from 2.69 s to 3.88 s: 3.2 s is mid-stroke, at speed.
MID_STROKE_S = 3.2


def nominal_with(*events: Event) -> Scenario:
    return load_builtin("nominal").replace(events=tuple(events))


def outcome(result: RunResult) -> str:
    """``"stable"`` or ``"diagnosed"``, after checking what each of them promises."""
    s = result.series
    period = result.plant.simulation.control_period
    assert all(np.all(np.isfinite(col)) for col in s.values()), "a recorded value is not finite"
    if result.diverged:
        assert result.error and re.match(r"t = \d+\.\d+ s: \S", result.error), result.error
        assert len(s["t_s"]) < round(result.scenario.duration_s / period)
        return "diagnosed"
    assert result.error is None
    assert len(s["t_s"]) == round(result.scenario.duration_s / period)
    for side in ("valve_left_v", "valve_right_v"):
        assert np.all((s[side] >= 0.0) & (s[side] <= 10.0))
    return "stable"


def final_rest(result: RunResult) -> dict[str, np.ndarray]:
    """Position and mean-pressure errors (m, bar) over the steady samples of the last 0.5 s of the run."""
    s = result.series
    steady = classify_samples(s["t_s"], s["z_ref_m"], s["p_mean_ref_pa"], 0.5) == SampleClass.STEADY
    mask = steady & (s["t_s"] >= s["t_s"][-1] - 0.5)
    assert np.count_nonzero(mask) > 100, "the run must end at rest"
    return {
        "z": (s["z_m"] - s["z_ref_m"])[mask],
        "p": (s["p_mean_pa"] - s["p_mean_ref_pa"])[mask] / BAR,
    }


def settles(result: RunResult) -> None:
    rest = final_rest(result)
    assert np.max(np.abs(rest["z"])) <= STEADY_BAR_M
    assert np.max(np.abs(rest["p"])) <= PRESSURE_STEADY_BAR_BAR


def meets_the_bars(result: RunResult) -> None:
    m = result.metrics
    assert m["max_position_error_moving_m"] <= MOVING_BAR_M
    assert m["max_position_error_steady_m"] <= STEADY_BAR_M
    assert m["max_mean_pressure_error_moving_bar"] <= PRESSURE_MOVING_BAR_BAR
    assert m["max_mean_pressure_error_steady_bar"] <= PRESSURE_STEADY_BAR_BAR


def test_supply_drop_for_good_stays_stable_and_holds_position() -> None:
    result = run_scenario(load_builtin("supply_drop"))  # 7 -> 5 bar at 3 s, for the rest of the run
    assert outcome(result) == "stable"
    assert result.metrics["max_position_error_moving_m"] <= MOVING_BAR_M
    assert np.max(np.abs(final_rest(result)["z"])) <= STEADY_BAR_M


def test_supply_drop_for_a_second_mid_stroke_recovers_fully() -> None:
    result = run_scenario(nominal_with(Event(MID_STROKE_S, "supply_pressure_bar", 5.0, 1.0)))
    assert outcome(result) == "stable"
    assert [text.split()[0] for _, text in result.events] == ["start", "end"]
    meets_the_bars(result)


def test_pressure_sensor_offset_and_freeze_then_encoder_jump() -> None:
    """sensor_faults: left +0.2 bar for 1 s, right frozen 0.3 s (recovered from), then a 1 mm encoder jump."""
    scenario = load_builtin("sensor_faults")
    glitch = next(ev for ev in scenario.events if ev.action == "encoder_glitch_m")
    assert glitch.duration_s is None
    result = run_scenario(scenario)
    assert outcome(result) == "stable"
    s = result.series
    before = s["t_s"] < glitch.time_s
    steady = classify_samples(s["t_s"], s["z_ref_m"], s["p_mean_ref_pa"], 0.5) == SampleClass.STEADY
    error = np.abs(s["z_m"] - s["z_ref_m"])
    assert np.max(error[before & steady]) <= STEADY_BAR_M  # the pressure faults left no lasting error
    # the controller follows the jumped encoder: the true carriage sits off by the jump
    assert np.mean(final_rest(result)["z"]) == pytest.approx(-glitch.value, abs=STEADY_BAR_M)


def test_pressure_offset_on_both_sensors_shifts_the_true_mean_pressure_by_the_offset() -> None:
    offset_bar = 0.3
    result = run_scenario(nominal_with(Event(2.0, "pressure_sensor_offset_bar", offset_bar, None, "both")))
    assert outcome(result) == "stable"
    rest = final_rest(result)
    assert np.max(np.abs(rest["z"])) <= STEADY_BAR_M
    assert np.mean(rest["p"]) == pytest.approx(-offset_bar, abs=0.004)  # measured 0.0015 bar off


def test_single_encoder_glitch_mid_stroke_is_ridden_out() -> None:
    result = run_scenario(nominal_with(Event(MID_STROKE_S, "encoder_glitch_m", 0.005, 0.002)))
    assert outcome(result) == "stable"
    meets_the_bars(result)


def test_valve_stuck_open_at_rest_recovers() -> None:
    result = run_scenario(load_builtin("valve_stuck"))  # left valve at 10 V for 50 ms at 2.0 s
    assert outcome(result) == "stable"
    settles(result)


def test_valve_stuck_venting_mid_stroke_is_felt_and_recovered_from() -> None:
    result = run_scenario(nominal_with(Event(MID_STROKE_S, "valve_stuck_v", 0.0, 0.3, "right")))
    assert outcome(result) == "stable"
    assert result.metrics["max_position_error_moving_m"] > 10 * MOVING_BAR_M  # the fault bites
    settles(result)


def test_huge_payload_step_mid_stroke_is_stable_or_diagnosed() -> None:
    result = run_scenario(nominal_with(Event(MID_STROKE_S, "carriage_mass_kg", 100.0)))
    if outcome(result) == "diagnosed":
        assert "end stop" in result.error or "non-finite" in result.error, result.error
        assert result.series["t_s"][-1] > MID_STROKE_S
    else:
        assert np.max(np.abs(final_rest(result)["z"])) <= STEADY_BAR_M


class _BrokenSensor(LoopHooks):
    """The left pressure sensor delivers NaN from t = 1 s on (a broken wire)."""

    def reading(self, t: float, reading: SensorReading) -> SensorReading:
        if t < 1.0:
            return reading
        return SensorReading(reading.t, reading.z, math.nan, reading.p_right)


def test_a_nan_reading_never_turns_into_a_silent_nan_run() -> None:
    from pam_axis.control.controller import Controller
    from pam_axis.twin.plant import Twin

    prepared = prepare(load_builtin("nominal").with_overrides(duration_s=2.0))
    twin = Twin(prepared.plant, seed=0)
    controller = Controller(prepared.config, prepared.reference)
    start = prepared.reference.at(0.0)
    with twin:
        p_left, p_right = twin.equilibrium_pressures(start.z, start.p_mean)
        twin.reset(z=start.z, p_left=p_left, p_right=p_right)
        loop = simulate(twin, controller, 2.0, hooks=_BrokenSensor())
    # the run ends at the broken sample with a diagnosis that names the sim time; no NaN reaches the record
    assert loop.diverged
    t_fault = loop.series["t_s"][-1] + 0.002  # the first sample the broken sensor gave
    assert t_fault == pytest.approx(1.0, abs=0.0021)
    assert loop.error.startswith(f"t = {t_fault:.4f} s") and "non-finite sensor reading" in loop.error
    assert all(np.all(np.isfinite(col)) for col in loop.series.values())
