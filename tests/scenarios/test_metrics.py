"""Run metrics from constructed series whose answers are known by construction."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest

from pam_axis.control.trajectory import Reference
from pam_axis.scenarios.outputs.metrics import (
    REQUIRED_COLUMNS,
    SampleClass,
    class_intervals,
    classify_samples,
    compute_metrics,
    rest_duration,
)

DT = 0.002
N = 1000  # 2 s
RAMP = (301, 400)  # z_ref changes into samples 301..400 (it ramps from 0 at sample 300 to 0.1 m at 400)


def constructed_series() -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Rest 0..300, move into 301..400, rest from 400 on; errors placed in each phase.

    Returns the series and the expected masks by construction: steady = samples 250..300 (0.5 s after t = 0)
    and 650..999 (0.5 s after sample 400, where z_ref took its final value).
    """
    i = np.arange(N)
    t = i * DT
    z_ref = np.where(i <= 300, 0.0, np.where(i >= 400, 0.1, 0.1 * (i - 300) / 100))
    p_ref = np.full(N, 4e5)
    e_z = np.zeros(N)
    e_p = np.zeros(N)
    e_z[350], e_z[380] = 2.0e-3, -1.5e-3  # moving
    e_z[500] = -5.0e-3  # settling after the move: in the overall max only
    e_z[100] = 4.0e-3  # settling at the start (0.2 s)
    e_z[700], e_z[290] = 2.0e-4, -2.5e-4  # steady
    e_p[360] = -0.8e5  # moving
    e_p[600] = 1.5e5  # settling
    e_p[900], e_p[260] = 0.05e5, -0.07e5  # steady
    nmpc = np.full(N, 1.0e-4)
    nmpc[::50] = 1.0e-3  # 20 samples of 1 ms
    nmpc[500] = 5.0e-3
    series = {
        "t_s": t,
        "z_m": z_ref + e_z,
        "z_ref_m": z_ref,
        "p_mean_pa": p_ref + e_p,
        "p_mean_ref_pa": p_ref,
        "nmpc_time_s": nmpc,
        "phi_rad": np.zeros(N),
    }
    steady = np.zeros(N, dtype=bool)
    steady[250:301] = True
    steady[650:] = True
    moving = np.zeros(N, dtype=bool)
    moving[RAMP[0] : RAMP[1] + 1] = True
    return series, {"steady": steady, "moving": moving, "e_z": e_z}


def test_classification_matches_construction():
    series, expect = constructed_series()
    classes = classify_samples(series["t_s"], series["z_ref_m"], series["p_mean_ref_pa"])
    np.testing.assert_array_equal(classes == SampleClass.MOVING, expect["moving"])
    np.testing.assert_array_equal(classes == SampleClass.STEADY, expect["steady"])
    np.testing.assert_array_equal(classes == SampleClass.SETTLING, ~expect["moving"] & ~expect["steady"])
    held = rest_duration(series["t_s"], series["z_ref_m"])
    # exact zeros: a moving sample has held for no time
    assert held[0] == 0.0 and held[300] == pytest.approx(0.6) and held[400] == 0.0
    assert held[999] == pytest.approx(599 * DT)


def test_metrics_of_the_constructed_run():
    series, _ = constructed_series()
    m = compute_metrics(series)
    assert m["max_position_error_m"] == pytest.approx(5.0e-3)
    assert m["max_position_error_moving_m"] == pytest.approx(2.0e-3)
    assert m["max_position_error_steady_m"] == pytest.approx(2.5e-4)
    squares = 2.0e-3**2 + 1.5e-3**2 + 5.0e-3**2 + 4.0e-3**2 + 2.0e-4**2 + 2.5e-4**2
    assert m["rms_position_error_m"] == pytest.approx(math.sqrt(squares / N))
    assert m["max_mean_pressure_error_moving_bar"] == pytest.approx(0.8)
    assert m["max_mean_pressure_error_steady_bar"] == pytest.approx(0.07)
    assert m["nmpc_step_time_median_s"] == pytest.approx(1.0e-4)
    assert m["nmpc_step_time_p99_s"] == pytest.approx(1.0e-3)  # the top 2 % of the samples are >= 1 ms
    assert m["nmpc_step_time_max_s"] == pytest.approx(5.0e-3)
    assert m["samples_moving"] == 100 and m["samples_steady"] == 51 + 350
    assert m["has_steady_samples"] is True


def test_rest_time_is_a_parameter():
    series, _ = constructed_series()
    m = compute_metrics(series, rest_time_s=1.0)  # only samples 900..999 are 1 s after the move
    assert m["samples_steady"] == 100
    assert m["max_position_error_steady_m"] == 0.0  # exact: z_m = z_ref_m + 0.0 there
    assert m["max_mean_pressure_error_steady_bar"] == pytest.approx(0.05)
    assert compute_metrics(series, rest_time_s=0.0)["samples_steady"] == N - 100


def test_a_pressure_move_at_constant_position_is_moving():
    series, _ = constructed_series()
    p_ref = series["p_mean_ref_pa"].copy()
    p_ref[700:750] = 4e5 + 1e3 * np.arange(1, 51)  # changes into samples 700..749
    p_ref[750:] = p_ref[749]
    series["p_mean_ref_pa"] = p_ref
    classes = classify_samples(series["t_s"], series["z_ref_m"], p_ref)
    assert np.all(classes[700:750] == SampleClass.MOVING)
    assert np.all(classes[750:999] == SampleClass.SETTLING)
    assert classes[999] == SampleClass.STEADY  # exactly 0.5 s after sample 749
    m = compute_metrics(series)
    assert m["samples_moving"] == 150 and m["samples_steady"] == 51 + 50 + 1  # 650..699 before the move


def test_jerk_limited_reference_classes_follow_its_segments():
    ref = Reference.plan(
        start_m=-0.33,
        waypoints_m=[0.33, -0.1],
        dwell_s=1.0,
        max_velocity=0.8,
        max_acceleration=3.0,
        max_jerk=30.0,
        lead_in_s=0.6,
    )
    t = np.arange(0.0, ref.duration, DT)
    s = ref.sample(t)
    classes = classify_samples(t, s["z"], s["p_mean"])
    inside = np.zeros(t.size, dtype=bool)
    for seg in ref.segments:
        inside |= (t > seg.t_start) & (t < seg.t_end)
        after = t >= seg.t_end + 0.5 + DT
        before_next = t < seg.t_end + 1.0
        assert np.all(classes[after & before_next] == SampleClass.STEADY)
        assert np.all(classes[(t > seg.t_end + DT) & (t < seg.t_end + 0.5 - DT)] == SampleClass.SETTLING)
    # every sample strictly inside a move is moving, none outside (up to the first sample after its end)
    assert np.all(classes[inside] == SampleClass.MOVING)
    first_after = [np.searchsorted(t, seg.t_end) for seg in ref.segments]
    outside_moving = (classes == SampleClass.MOVING) & ~inside
    outside_moving[first_after] = False
    assert not np.any(outside_moving)
    assert np.all(classes[t < 0.6] != SampleClass.MOVING)


def test_csv_round_trip_gives_the_same_metrics():
    series, _ = constructed_series()
    names = list(REQUIRED_COLUMNS)
    buf = io.StringIO()
    np.savetxt(
        buf,
        np.column_stack([series[n] for n in names]),
        delimiter=",",
        header=",".join(names),
        comments="",
        fmt="%.17g",
    )
    buf.seek(0)
    table = np.genfromtxt(buf, delimiter=",", names=True)
    again = compute_metrics({n: table[n] for n in names})
    assert again == compute_metrics(series)


def test_no_steady_and_no_moving_samples_give_nan():
    series, _ = constructed_series()
    m = compute_metrics(series, rest_time_s=5.0)
    assert math.isnan(m["max_position_error_steady_m"])
    assert math.isnan(m["max_mean_pressure_error_steady_bar"])
    assert m["has_steady_samples"] is False and m["samples_steady"] == 0
    assert m["max_position_error_moving_m"] == pytest.approx(2.0e-3)
    still = dict(series, z_ref_m=np.zeros(N))
    m = compute_metrics(still)
    assert math.isnan(m["max_position_error_moving_m"]) and m["samples_moving"] == 0
    assert m["samples_steady"] == N - 250


def test_empty_series_gives_nan_not_an_exception():
    m = compute_metrics({name: np.zeros(0) for name in REQUIRED_COLUMNS})
    for key, value in m.items():
        if key.startswith(("max_", "rms_", "nmpc_")):
            assert math.isnan(value), key
    assert m["samples_moving"] == 0 and m["has_steady_samples"] is False


def test_nan_in_the_run_propagates_and_nan_nmpc_times_are_ignored():
    series, _ = constructed_series()
    z = series["z_m"].copy()
    z[420] = np.nan
    m = compute_metrics(dict(series, z_m=z))
    assert math.isnan(m["max_position_error_m"]) and math.isnan(m["rms_position_error_m"])
    times = series["nmpc_time_s"].copy()
    times[:10] = np.nan
    assert compute_metrics(dict(series, nmpc_time_s=times))["nmpc_step_time_max_s"] == pytest.approx(5e-3)
    no_times = compute_metrics(dict(series, nmpc_time_s=np.full(N, np.nan)))
    assert math.isnan(no_times["nmpc_step_time_median_s"]) and math.isnan(no_times["nmpc_step_time_p99_s"])


def test_bad_series_raise_value_errors():
    series, _ = constructed_series()
    with pytest.raises(ValueError, match=r"different lengths \(.*z_m: 999"):
        compute_metrics(dict(series, z_m=series["z_m"][:-1]))
    with pytest.raises(ValueError, match="no column 'p_mean_ref_pa'"):
        compute_metrics({k: v for k, v in series.items() if k != "p_mean_ref_pa"})
    with pytest.raises(ValueError, match="must be 1-D"):
        compute_metrics(dict(series, z_m=series["z_m"].reshape(10, 100)))
    with pytest.raises(ValueError, match="strictly increasing"):
        compute_metrics(dict(series, t_s=series["t_s"][::-1]))
    with pytest.raises(ValueError, match="rest_time_s"):
        compute_metrics(series, rest_time_s=-0.5)


def test_class_intervals():
    series, _ = constructed_series()
    classes = classify_samples(series["t_s"], series["z_ref_m"])
    runs = class_intervals(series["t_s"], classes)
    assert [c for _, _, c in runs] == [
        SampleClass.SETTLING,
        SampleClass.STEADY,
        SampleClass.MOVING,
        SampleClass.SETTLING,
        SampleClass.STEADY,
    ]
    assert runs[2][:2] == pytest.approx((301 * DT, 400 * DT))
    assert runs[-1][:2] == pytest.approx((650 * DT, 999 * DT))
    assert class_intervals(np.zeros(0), np.zeros(0)) == []
