"""The closed loop on the twin: the plain loop's contract (fast) and the paper's closed-loop numbers (slow).

The slow tests run the default plant (force fit A, hysteresis, friction, spool lag, encoder quantisation,
pressure noise) on the paper's trajectory, -0.33 m <-> +0.33 m, 0.8 m/s, 3 m/s^2, 30 m/s^3, 4 bar mean
pressure, 1.5 s dwell, two full strokes each way, and hold the errors against the paper's section V
(docs/parameters.md section 11). One closed-loop run per case; the runs are shared between the tests through a
module-level cache.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import robustness_floors

from pam_axis.control.controller import Controller, ControllerConfig
from pam_axis.control.trajectory import Reference
from pam_axis.scenarios.closed_loop.loop import COLUMNS, LoopHooks, LoopResult, simulate
from pam_axis.scenarios.outputs.bars import (
    PRESSURE_MOVING_BAR_BAR,
    PRESSURE_STEADY_BAR_BAR,
    STEADY_BAR_M,
    moving_bar_m,
)
from pam_axis.scenarios.outputs.metrics import compute_metrics
from pam_axis.twin.params import PlantParameters
from pam_axis.twin.plant import Twin

WAYPOINTS = [0.33, -0.33, 0.33, -0.33]
#: A second trajectory, unlike the one the observer gain was tuned on: strokes of different lengths, ending
#: at rest inside the workspace as well as at its ends.
SECOND_WAYPOINTS = [0.12, -0.2, 0.33, -0.05, -0.33]
#: Noise seeds the paper's bars are also checked with (seed 0 is the default case).
SEEDS = (1, 2, 3, 4)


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
    seed: int = 0,
) -> tuple[LoopResult, Controller]:
    ref = ref if ref is not None else paper_reference()
    ctrl = Controller(ControllerConfig(observer=observer), ref)
    twin = Twin(PlantParameters().with_carriage_mass(mass), seed=seed)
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
            **{f"seed{k}": {"seed": k} for k in SEEDS},
            **{f"seed{k}_43kg": {"mass": 43.0, "seed": k} for k in SEEDS},
            "second_trajectory": {"ref": paper_reference(waypoints=SECOND_WAYPOINTS)},
            "second_trajectory_43kg": {"mass": 43.0, "ref": paper_reference(waypoints=SECOND_WAYPOINTS)},
        }[name]
        result, ctrl = run(**kwargs)
        metrics = compute_metrics(result.series)
        _RUNS[name] = (metrics, result, ctrl.stats)
        mm = {k: metrics[f"max_position_error_{k}_m"] * 1e3 for k in ("moving", "steady")}
        bar = {k: metrics[f"max_mean_pressure_error_{k}_bar"] for k in ("moving", "steady")}
        print(
            f"\n{name}: max {metrics['max_position_error_m'] * 1e3:.3f} mm, moving {mm['moving']:.3f} mm, "
            f"steady {mm['steady']:.3f} mm, p_M moving "
            f"{bar['moving']:.3f} bar, steady {bar['steady']:.3f} bar, NMPC median "
            f"{metrics['nmpc_step_time_median_s'] * 1e6:.1f} us, fallbacks {ctrl.stats['cholesky_fallbacks']}"
        )
    return _RUNS[name]


def assert_paper_bars(m: dict, result: LoopResult, mass: float) -> None:
    """Return the paper's bars for a run at this carriage mass (2 mm below 43 kg, 6 mm from 43 kg)."""
    assert not result.diverged, result.error
    bar = moving_bar_m(mass)
    # the paper's max error bounds the whole run: the 0.5 s of settling after each arrival too
    assert m["max_position_error_m"] <= bar
    assert m["max_position_error_moving_m"] <= bar
    assert m["max_position_error_steady_m"] <= STEADY_BAR_M
    assert m["max_mean_pressure_error_moving_bar"] <= PRESSURE_MOVING_BAR_BAR
    assert m["max_mean_pressure_error_steady_bar"] <= PRESSURE_STEADY_BAR_BAR


@pytest.mark.slow
def test_nominal_meets_the_paper():
    m, result, stats = _case("nominal")
    assert_paper_bars(m, result, 18.0)
    assert m["samples_steady"] > 1000  # four dwells of 1 s each counted as steady
    assert stats["cholesky_fallbacks"] == 0


@pytest.mark.slow
@pytest.mark.parametrize(("case", "mass"), [("mass_43kg", 43.0), ("mass_25kg", 25.0)])
def test_heavier_carriage_same_controller(case, mass):
    """Fig. 7: the carriage 25 kg heavier (43 kg): max error <= 6 mm, steady <= 0.3 mm; 25 kg: 2 mm."""
    m, result, _ = _case(case)
    assert_paper_bars(m, result, mass)


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("mass", [18.0, 43.0])
def test_paper_bars_hold_for_other_noise_seeds(seed, mass):
    m, result, _ = _case(f"seed{seed}" + ("_43kg" if mass == 43.0 else ""))
    assert_paper_bars(m, result, mass)


def _second(case: str):
    reason = robustness_floors.CLOSED_LOOP_SHORTFALL.get(case)
    return pytest.param(case, marks=robustness_floors.expected_shortfall(reason)) if reason else case


@pytest.mark.slow
@pytest.mark.parametrize("case", [_second("second_trajectory"), _second("second_trajectory_43kg")])
def test_paper_bars_hold_on_a_second_trajectory(case):
    """Strokes of 0.45, 0.32, 0.53, 0.38 and 0.28 m, rest inside the workspace: not the tuning trajectory."""
    mass = 43.0 if case.endswith("_43kg") else 18.0
    m, result, _ = _case(case)
    ceiling = robustness_floors.CLOSED_LOOP_CEILING_M.get(case)
    if ceiling is not None:  # a known shortfall: no worse than its ceiling
        robustness_floors.check_ceiling(case, m["max_position_error_m"], ceiling, result.diverged)
    assert m["samples_steady"] > 5 * 400  # five dwells, each steady for 1 s at 2 ms
    assert_paper_bars(m, result, mass)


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


# ------------------------------------------------------------ slow: the results page and the benchmark
# results say what the runs give
RESULTS_PAGE = Path(__file__).resolve().parents[2] / "docs" / "results.md"
RESULTS = Path(__file__).resolve().parents[2] / "benchmarks" / "results"
#: Rows of the results table of docs/results.md (by the start of their first cell) and the case each reports.
RESULTS_ROWS = {
    "18 kg (paper": "nominal",
    "25 kg, same controller": "mass_25kg",
    "43 kg = 18 + 25": "mass_43kg",
    "18 kg, observer off": "observer_off",
    "43 kg, observer off": "observer_off_43kg",
}


def _as_printed(value: float, text: str) -> str:
    """``value`` formatted with as many decimals as ``text`` shows."""
    decimals = len(text.split(".", 1)[1]) if "." in text else 0
    return f"{value:.{decimals}f}"


def _results_page_rows() -> dict[str, list[str]]:
    lines = RESULTS_PAGE.read_text().split("| case | max position error moving", 1)[1].splitlines()[2:]
    rows = {}
    for line in lines:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        label = next(k for k in RESULTS_ROWS if cells[0].startswith(k))
        rows[RESULTS_ROWS[label]] = cells[1:]
    return rows


@pytest.mark.slow
def test_results_page_table_is_what_the_runs_give():
    """Every figure of the results table (docs/results.md), to the printed digit, and the observer ratios."""
    rows = _results_page_rows()
    assert sorted(rows) == sorted(RESULTS_ROWS.values())
    for case, (moving, steady, pressures) in rows.items():
        m = _case(case)[0]
        moving, steady = moving.removesuffix(" mm"), steady.removesuffix(" mm")
        p_moving, p_steady = pressures.removesuffix(" bar").split(" / ")
        assert moving == _as_printed(m["max_position_error_moving_m"] * 1e3, moving), case
        assert steady == _as_printed(m["max_position_error_steady_m"] * 1e3, steady), case
        assert p_moving == _as_printed(m["max_mean_pressure_error_moving_bar"], p_moving), case
        assert p_steady == _as_printed(m["max_mean_pressure_error_steady_bar"], p_steady), case
    text = " ".join(RESULTS_PAGE.read_text().split())
    ratio = re.search(
        r"steady-state error at 18 kg is (\d+\.\d)x and the error while moving at 43 kg (\d+\.\d)x", text
    )
    assert ratio is not None
    steady = (
        _case("observer_off")[0]["max_position_error_steady_m"]
        / _case("nominal")[0]["max_position_error_steady_m"]
    )
    moving = (
        _case("observer_off_43kg")[0]["max_position_error_moving_m"]
        / _case("mass_43kg")[0]["max_position_error_moving_m"]
    )
    assert ratio.groups() == (f"{steady:.1f}", f"{moving:.1f}")


@pytest.mark.slow
def test_benchmark_results_hold_the_errors_of_todays_nominal_run():
    """Check that the benchmark JSONs (and the docs/results.md table made from them) hold today's figures.

    Their deterministic figures, the tracking errors of the nominal run, equal a fresh run's.
    """
    m = _case("nominal")[0]
    loop = json.loads((RESULTS / "closed_loop.json").read_text())
    assert loop["runs"] and all(
        r["max_position_error_m"] == pytest.approx(m["max_position_error_m"], rel=1e-9) for r in loop["runs"]
    )
    peer = json.loads((RESULTS / "peer_ipopt.json").read_text())["project"]["metrics"]
    for key in (
        "max_position_error_m",
        "max_position_error_moving_m",
        "max_position_error_steady_m",
        "max_mean_pressure_error_moving_bar",
        "max_mean_pressure_error_steady_bar",
    ):
        assert peer[key] == pytest.approx(m[key], rel=1e-9), key
