"""The shipped robustness sweeps: the 64-sample Monte Carlo on both engines, the carriage-mass grid."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import sweep_helpers

from pam_axis.scenarios.outputs.bars import STEADY_BAR_M, moving_bar_m
from pam_axis.scenarios.sweeps.run import build_tasks, run_sweep
from pam_axis.scenarios.sweeps.spec import load_spec
from pam_axis.scenarios.sweeps.summary import SUMMARY_FILE, failed

SWEEPS = Path(__file__).resolve().parents[1] / "scenarios" / "builtin" / "sweeps"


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
    for name in ("local", "dask"):
        summary = (tmp_path / name / SUMMARY_FILE).read_text()
        assert re.search(r"\| \*\*all bars\*\* \| .* \| \*\*\d+ / 64 \(\d+\.\d %\)\*\* \|", summary), summary
    assert (tmp_path / "local" / SUMMARY_FILE).read_text() == (tmp_path / "dask" / SUMMARY_FILE).read_text()


@pytest.mark.slow
def test_mass_grid_reports_the_error_growth(tmp_path: Path) -> None:
    spec = load_spec(SWEEPS / "mass_grid.toml")
    result = run_sweep(spec, tmp_path / "out", workers=2, progress=False)
    rows = {r["carriage_mass_kg"]: r for r in result.rows}
    assert sorted(rows) == [10.0, 15.0, 18.0, 20.0, 25.0, 30.0, 35.0, 40.0, 43.0, 45.0]
    assert not [m for m, r in rows.items() if failed(r)]
    moving = {m: r["max_position_error_moving_m"] for m, r in rows.items()}
    # heavier than the controller's 18 kg model: the error grows with the mass
    assert moving[25.0] < moving[35.0] < moving[45.0]
    assert moving[43.0] > 2.0 * moving[18.0]
    for m in (18.0, 25.0, 43.0):  # the paper's cases meet their bars
        assert moving[m] <= moving_bar_m(m)
        assert rows[m]["max_position_error_steady_m"] <= STEADY_BAR_M
    summary = (tmp_path / "out" / SUMMARY_FILE).read_text()
    table = summary.split("## By carriage_mass_kg", 1)[1]
    assert all(f"| {m:.4g} |" in table for m in rows)
