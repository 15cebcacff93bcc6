"""The closed loop on the twin: the plain loop's contract (fast) and the paper's closed-loop numbers (slow).

The slow tests run the default plant (force fit A, hysteresis, friction, spool lag, encoder quantisation,
pressure noise) on the paper's trajectory, -0.33 m <-> +0.33 m, 0.8 m/s, 3 m/s^2, 30 m/s^3, 4 bar mean
pressure, 1.5 s dwell, two full strokes each way, and hold the errors against the paper's section V
(docs/parameters.md section 11). One closed-loop run per case; the runs are shared between the tests through a
module-level cache.
"""

from __future__ import annotations

import numpy as np
import pytest

from pam_axis.control.controller import Controller, ControllerConfig
from pam_axis.control.trajectory import Reference
from pam_axis.scenarios.closed_loop.loop import COLUMNS, LoopHooks, LoopResult, simulate
from pam_axis.scenarios.outputs.bars import (
    MOVING_BAR_HEAVY_M,
    MOVING_BAR_M,
    PRESSURE_MOVING_BAR_BAR,
    PRESSURE_STEADY_BAR_BAR,
    STEADY_BAR_M,
)
from pam_axis.scenarios.outputs.metrics import compute_metrics
from pam_axis.twin.params import PlantParameters
from pam_axis.twin.plant import Twin

WAYPOINTS = [0.33, -0.33, 0.33, -0.33]


def paper_reference(max_acceleration: float = 3.0, waypoints=WAYPOINTS) -> Reference:
    return Reference.plan(
        start_m=-0.33,
        waypoints_m=waypoints,
        dwell_s=1.5,
        max_velocity=0.8,
        max_acceleration=max_acceleration,
        max_jerk=30.0,
        mean_pressure=4.0e5,
    )


def run(
    mass: float = 18.0,
    observer: bool = True,
    ref: Reference | None = None,
    duration: float | None = None,
    hooks: LoopHooks | None = None,
    progress=None,
) -> tuple[LoopResult, Controller]:
    ref = ref if ref is not None else paper_reference()
    ctrl = Controller(ControllerConfig(observer=observer), ref)
    twin = Twin(PlantParameters().with_carriage_mass(mass), seed=0)
    with twin:
        p_l, p_r = twin.equilibrium_pressures(-0.33, 4.0e5)
        twin.reset(z=-0.33, p_left=p_l, p_right=p_r)
        result = simulate(twin, ctrl, duration or ref.duration, hooks=hooks, progress=progress)
    return result, ctrl


# ------------------------------------------------------------------------------------------------ fast:
# contract
def test_series_has_exactly_the_contract_columns():
    ref = paper_reference(waypoints=[0.33])
    result, ctrl = run(ref=ref, duration=0.3)
    s = result.series
    assert tuple(s) == COLUMNS
    n = round(0.3 / 0.002)
    assert all(v.shape == (n,) for v in s.values())
    assert all(np.all(np.isfinite(v)) for v in s.values())
    assert not result.diverged and result.error is None
    np.testing.assert_allclose(np.diff(s["t_s"]), 0.002, atol=1e-12)
    np.testing.assert_allclose(s["z_ref_m"], ref.sample(s["t_s"])["z"])
    np.testing.assert_allclose(s["p_mean_pa"], 0.5 * (s["p_left_pa"] + s["p_right_pa"]))
    assert np.all((s["valve_left_v"] >= 0.0) & (s["valve_left_v"] <= 10.0))
    assert np.all(s["nmpc_time_s"] > 0.0)
    assert s["tau_u_hat_nm"][-1] == ctrl.last.tau_u_hat  # exact: the series stores the controller's value
    assert result.controller_stats["steps"] == n
    assert result.wall_time_s > 0.0


class _Recorder(LoopHooks):
    def __init__(self, voltages=None, offset=0.0):
        self.times, self.fixed, self.offset = [], voltages, offset

    def before_step(self, t, twin):
        self.times.append(t)

    def reading(self, t, reading):
        return type(reading)(reading.t, reading.z + self.offset, reading.p_left, reading.p_right)

    def voltages(self, t, voltages):
        return self.fixed if self.fixed is not None else voltages


def test_hooks_and_progress():
    fractions = []
    hooks = _Recorder()
    result, _ = run(
        ref=paper_reference(waypoints=[0.33]), duration=0.2, hooks=hooks, progress=fractions.append
    )
    assert hooks.times == pytest.approx(list(result.series["t_s"]))
    # exact: a finished run reports the fraction 1.0 itself
    assert fractions[-1] == 1.0 and fractions == sorted(fractions) and len(fractions) >= 10
    # a reading fault reaches the controller: a 5 mm encoder offset moves the carriage by -5 mm
    faulty, _ = run(ref=paper_reference(waypoints=[0.33]), duration=1.0, hooks=_Recorder(offset=5e-3))
    assert faulty.series["z_m"][-1] - faulty.series["z_ref_m"][-1] == pytest.approx(-5e-3, abs=1e-3)


def test_twin_error_ends_the_run_as_diverged():
    """A valve fault that fills one muscle and vents the other drives the carriage into the end stop."""
    result, _ = run(
        ref=paper_reference(waypoints=[0.33]), duration=3.0, hooks=_Recorder(voltages=(10.0, 0.0))
    )
    assert result.diverged
    assert "t = " in result.error and "end stop" in result.error
    n = result.series["t_s"].size
    assert 0 < n < round(3.0 / 0.002)
    assert all(v.size == n for v in result.series.values())


class _NanAfter(LoopHooks):
    def __init__(self, t_fault: float, voltages: bool = False):
        self.t_fault, self.on_voltages = t_fault, voltages

    def reading(self, t, reading):
        if t >= self.t_fault and not self.on_voltages:
            return type(reading)(reading.t, reading.z, float("nan"), reading.p_right)
        return reading

    def voltages(self, t, voltages):
        return (float("nan"), voltages[1]) if t >= self.t_fault and self.on_voltages else voltages


@pytest.mark.parametrize("on_voltages", [False, True], ids=["nan-reading", "nan-voltage"])
def test_non_finite_signal_ends_the_run_with_its_sim_time(on_voltages):
    result, _ = run(ref=paper_reference(waypoints=[0.33]), duration=0.5, hooks=_NanAfter(0.1, on_voltages))
    assert result.diverged
    assert result.error.startswith("t = 0.1000 s")
    assert "finite" in result.error
    assert result.series["t_s"].size == round(0.1 / 0.002) + (1 if on_voltages else 0)
    assert all(np.all(np.isfinite(v)) for k, v in result.series.items() if k != "valve_left_v")


def test_bad_duration():
    with pytest.raises(ValueError, match="duration_s"):
        run(duration=-1.0)


# ------------------------------------------------------------------------------------ slow: the paper's
# numbers
_RUNS: dict[str, tuple[dict, LoopResult, dict]] = {}


def _case(name: str) -> tuple[dict, LoopResult, dict]:
    if name not in _RUNS:
        kwargs = {
            "nominal": {},
            "mass_43kg": {"mass": 43.0},
            "mass_25kg": {"mass": 25.0},
            "observer_off": {"observer": False},
            "observer_off_43kg": {"mass": 43.0, "observer": False},
            "saturation_43kg": {"mass": 43.0, "ref": paper_reference(4.0)},
        }[name]
        result, ctrl = run(**kwargs)
        metrics = compute_metrics(result.series)
        _RUNS[name] = (metrics, result, ctrl.stats)
        mm = {k: metrics[f"max_position_error_{k}_m"] * 1e3 for k in ("moving", "steady")}
        bar = {k: metrics[f"max_mean_pressure_error_{k}_bar"] for k in ("moving", "steady")}
        print(
            f"\n{name}: moving {mm['moving']:.3f} mm, steady {mm['steady']:.3f} mm, p_M moving "
            f"{bar['moving']:.3f} bar, steady {bar['steady']:.3f} bar, NMPC median "
            f"{metrics['nmpc_step_time_median_s'] * 1e6:.1f} us, fallbacks {ctrl.stats['cholesky_fallbacks']}"
        )
    return _RUNS[name]


@pytest.mark.slow
def test_nominal_meets_the_paper():
    m, result, stats = _case("nominal")
    assert not result.diverged
    assert m["max_position_error_moving_m"] <= MOVING_BAR_M
    assert m["max_position_error_steady_m"] <= STEADY_BAR_M
    assert m["max_mean_pressure_error_moving_bar"] <= PRESSURE_MOVING_BAR_BAR
    assert m["max_mean_pressure_error_steady_bar"] <= PRESSURE_STEADY_BAR_BAR
    assert m["samples_steady"] > 1000  # four dwells of 1 s each counted as steady
    assert stats["cholesky_fallbacks"] == 0


@pytest.mark.slow
@pytest.mark.parametrize("case", ["mass_43kg", "mass_25kg"])
def test_heavier_carriage_same_controller(case):
    """Fig. 7: the carriage 25 kg heavier (43 kg), and 25 kg: max error <= 6 mm, steady <= 0.3 mm."""
    m, result, _ = _case(case)
    assert not result.diverged
    assert m["max_position_error_m"] <= MOVING_BAR_HEAVY_M
    assert m["max_position_error_steady_m"] <= STEADY_BAR_M
    assert m["max_mean_pressure_error_moving_bar"] <= PRESSURE_MOVING_BAR_BAR
    assert m["max_mean_pressure_error_steady_bar"] <= PRESSURE_STEADY_BAR_BAR


@pytest.mark.slow
def test_observer_earns_its_place():
    """Observer off: the steady-state error (18 kg) and the error while moving (43 kg) are clearly larger."""
    on, _, _ = _case("nominal")
    off, result, _ = _case("observer_off")
    on43, _, _ = _case("mass_43kg")
    off43, _, _ = _case("observer_off_43kg")
    rows = ["| case | moving on / off (mm) | steady on / off (mm) |"]
    for label, a, b in (("18 kg", on, off), ("43 kg", on43, off43)):
        mov = [x["max_position_error_moving_m"] * 1e3 for x in (a, b)]
        std = [x["max_position_error_steady_m"] * 1e3 for x in (a, b)]
        rows.append(f"| {label} | {mov[0]:.3f} / {mov[1]:.3f} | {std[0]:.3f} / {std[1]:.3f} |")
    print("\n" + "\n".join(rows))
    assert not result.diverged
    assert off["max_position_error_steady_m"] > 2.0 * on["max_position_error_steady_m"]
    assert off["max_position_error_moving_m"] > 2.0 * on["max_position_error_moving_m"]
    assert off43["max_position_error_moving_m"] > 2.0 * on43["max_position_error_moving_m"]


@pytest.mark.slow
def test_valve_saturation_does_not_destabilise_the_loop():
    """Saturated valves do not destabilise the loop.

    43 kg with a 4 m/s^2 reference asks for more than the muscles give mid-stroke: the valves saturate, the
    error stays bounded and the carriage settles at every dwell.
    """
    m, result, stats = _case("saturation_43kg")
    s = result.series
    assert not result.diverged
    saturated = np.mean((s["valve_left_v"] <= 0.0) | (s["valve_left_v"] >= 10.0))
    assert saturated > 0.02
    assert stats["active_inputs"] > 0
    assert m["max_position_error_m"] < 25e-3
    # the last 0.2 s of every dwell: settled
    err = np.abs(s["z_m"] - s["z_ref_m"])
    t = s["t_s"]
    ref = paper_reference(4.0)
    for seg in ref.segments:
        end_of_dwell = (t > seg.t_end + 1.3) & (t <= seg.t_end + 1.5)
        assert end_of_dwell.any()
        assert err[end_of_dwell].max() < STEADY_BAR_M
