"""The shipped robustness sweeps: the 64-sample Monte Carlo on both engines, the carriage-mass grid.

The Monte Carlo pass rates are held to the floors of ``tests/helpers/robustness_floors.py`` (today's
figures; they
rise as the controller improves). The mass grid is checked at every mass against the bar that applies there;
the masses where the controller misses the paper's bar today are strict expected failures named there.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import robustness_floors
import sweep_helpers

from pam_axis.scenarios.outputs.bars import (
    PRESSURE_MOVING_BAR_BAR,
    PRESSURE_STEADY_BAR_BAR,
    STEADY_BAR_M,
    moving_bar_m,
)
from pam_axis.scenarios.sweeps.run import build_tasks, run_sweep
from pam_axis.scenarios.sweeps.spec import load_spec
from pam_axis.scenarios.sweeps.summary import SUMMARY_FILE, failed, pass_rates

SWEEPS = Path(__file__).resolve().parents[3] / "scenarios" / "builtin" / "sweeps"


@pytest.mark.slow
def test_monte_carlo_64_gives_identical_rows_on_local_and_dask(tmp_path: Path) -> None:
    """The shipped 64-sample Monte Carlo at full length (nominal scenario; about a minute per engine here)."""
    spec = load_spec(SWEEPS / "monte_carlo.toml")
    tasks = build_tasks(spec)
    assert len(tasks) == 64
    local = run_sweep(spec, tmp_path / "local", tasks=tasks, engine="local", workers=2, progress=False)
    dask = run_sweep(spec, tmp_path / "dask", tasks=tasks, engine="dask", workers=2, progress=False)
    assert len(local.rows) == len(dask.rows) == 64
    assert sweep_helpers.deterministic(local.rows) == sweep_helpers.deterministic(dask.rows)
    assert not [r["sample"] for r in local.rows if failed(r)], "every sample must finish"
    assert all(r["sim_time_s"] == pytest.approx(10.768, abs=0.002) for r in local.rows)
    summary = (tmp_path / "local" / SUMMARY_FILE).read_text()
    assert summary == (tmp_path / "dask" / SUMMARY_FILE).read_text()
    # the pass rates are floors at today's figures (tests/helpers/robustness_floors.py): they may rise,
    # never fall
    rates = pass_rates(local.rows)
    print("\nMonte Carlo pass rates: " + ", ".join(f"{k} {n} / {d}" for k, (n, d) in rates.items()))
    for title, floor in robustness_floors.MONTE_CARLO_PASSED.items():
        passed, counted = rates[title]
        assert counted == 64, title
        assert passed >= floor, f"{title}: {passed} / 64 passed, floor {floor}"
    all_passed = rates["all"][0]
    rate = f"{all_passed} / 64 ({100 * all_passed / 64:.1f} %)"
    assert f"| **all bars** | every bar met, run finished | **{rate}** |" in summary
    # the overall maximum (the settling after each arrival included) within the bar of the sample's mass
    within = [r["max_position_error_m"] <= moving_bar_m(r["carriage_mass_kg"]) for r in local.rows]
    print(f"overall max within the moving bar: {sum(within)} / 64")
    assert sum(within) >= robustness_floors.MONTE_CARLO_OVERALL_WITHIN_BAR


MASSES = [10.0, 15.0, 18.0, 20.0, 25.0, 30.0, 35.0, 40.0, 43.0, 45.0]


@pytest.fixture(scope="module")
def mass_grid(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[float, dict], str]:
    """Run the shipped mass grid once for the module: rows by carriage mass and the summary text."""
    out = tmp_path_factory.mktemp("mass_grid") / "out"
    result = run_sweep(load_spec(SWEEPS / "mass_grid.toml"), out, workers=2, progress=False)
    return {r["carriage_mass_kg"]: r for r in result.rows}, (out / SUMMARY_FILE).read_text()


@pytest.mark.slow
def test_mass_grid_reports_the_error_growth(mass_grid: tuple[dict[float, dict], str]) -> None:
    rows, summary = mass_grid
    assert sorted(rows) == MASSES
    assert not [m for m, r in rows.items() if failed(r)]
    moving = {m: r["max_position_error_moving_m"] for m, r in rows.items()}
    # heavier than the controller's 18 kg model: the error grows with the mass
    assert moving[25.0] < moving[35.0] < moving[45.0]
    assert moving[43.0] > 2.0 * moving[18.0]
    table = summary.split("## By carriage_mass_kg", 1)[1]
    assert all(f"| {m:.4g} |" in table for m in rows)


@pytest.mark.slow
@pytest.mark.parametrize("mass", MASSES)
def test_mass_grid_steady_and_pressure_bars_at_every_mass(mass: float, mass_grid) -> None:
    row = mass_grid[0][mass]
    assert row["max_position_error_steady_m"] <= STEADY_BAR_M
    assert row["max_mean_pressure_error_moving_bar"] <= PRESSURE_MOVING_BAR_BAR
    assert row["max_mean_pressure_error_steady_bar"] <= PRESSURE_STEADY_BAR_BAR


def _position_param(mass: float):
    reason = robustness_floors.MASS_GRID_POSITION_SHORTFALL.get(mass)
    return pytest.param(mass, marks=robustness_floors.expected_shortfall(reason)) if reason else mass


@pytest.mark.slow
@pytest.mark.parametrize("mass", [_position_param(m) for m in MASSES])
def test_mass_grid_position_bar_at_every_mass(mass: float, mass_grid) -> None:
    """The bar that applies at this mass (2 mm below 43 kg, 6 mm from 43 kg), over the whole run.

    A mass that misses it today (a strict expected failure) is held to its ceiling instead.
    """
    row = mass_grid[0][mass]
    ceiling = robustness_floors.MASS_GRID_POSITION_CEILING_M.get(mass)
    if ceiling is not None:
        worst = max(row["max_position_error_moving_m"], row["max_position_error_m"])
        robustness_floors.check_ceiling(f"mass grid, {mass:g} kg", worst, ceiling, failed(row))
    assert row["max_position_error_moving_m"] <= moving_bar_m(mass)
    assert row["max_position_error_m"] <= moving_bar_m(mass)
