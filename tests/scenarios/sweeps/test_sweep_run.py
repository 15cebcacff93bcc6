"""Sweeps end to end on real (short) closed-loop runs: rows, determinism across engines, failures, resume."""

from __future__ import annotations

import functools
import logging
import math
from collections.abc import Iterator
from pathlib import Path

import pytest
import sweep_helpers

from pam_axis.scenarios.sweeps.run import SweepInterrupted, build_tasks, run_sample, run_sweep
from pam_axis.scenarios.sweeps.spec import parse_spec
from pam_axis.scenarios.sweeps.store import CSV_FILE, PARQUET_FILE, SPEC_FILE, StoreError, read_rows
from pam_axis.scenarios.sweeps.summary import FIGURE_FILE, SUMMARY_FILE

#: One short move (-0.33 -> -0.1 m) with a 0.6 s dwell each side: moving and steady phases in about 1.3 s.
SHORT_SCENARIO = """
name = "short_move"
[trajectory]
start_m = -0.33
waypoints_m = [-0.1]
dwell_s = 0.6
"""


@pytest.fixture
def scenario_file(tmp_path: Path) -> Path:
    path = tmp_path / "short_move.toml"
    path.write_text(SHORT_SCENARIO)
    return path


#: Where a test is about the orchestration (rows, resume, engines), not the tracking: the move only, 0.5 s.
ORCHESTRATION_S = 0.5


def mc_spec(scenario_file: Path, samples: int = 6, duration_s: float | None = None):
    data = {
        "name": "mc_small",
        "scenario": str(scenario_file),
        "seed": 11,
        "monte_carlo": {
            "samples": samples,
            "seed": 5,
            "carriage_mass_kg": {"uniform": [18.0, 43.0]},
            "friction_scale": {"log_uniform": [0.5, 2.0]},
            "valve_conductance_scale": {"uniform": [0.8, 1.2]},
        },
    }
    if duration_s is not None:
        data["duration_s"] = duration_s
    return parse_spec(data)


@pytest.fixture(scope="module")
def dask_scheduler() -> Iterator[str]:
    """Start one two-worker Dask LocalCluster for the module's sweeps; give its scheduler's address.

    The scheduler (in this process) allows one retry of a task whose worker died instead of its default
    three: each retry costs a new worker process. The workers that a test kills are restarted by their
    nannies, with the sweep's worker plugin (registered on the scheduler) installed again.
    """
    import dask
    from distributed import LocalCluster

    with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
        cluster = LocalCluster(
            n_workers=2, processes=True, threads_per_worker=1, host="127.0.0.1", dashboard_address=None,
            silence_logs=logging.ERROR,
        )  # fmt: skip
    with cluster:
        yield cluster.scheduler_address


def test_sweep_writes_a_row_per_sample_and_the_summary(tmp_path: Path, scenario_file: Path) -> None:
    spec = mc_spec(scenario_file)
    out = tmp_path / "out"
    result = run_sweep(spec, out, workers=2, progress=False)
    rows = read_rows(out / PARQUET_FILE)
    assert result.executed == 6 and [r["sample"] for r in rows] == list(range(6))
    for row, sample in zip(rows, spec.samples(), strict=True):
        assert row["seed"] == 11 + sample.index
        assert row["carriage_mass_kg"] == sample.values["carriage_mass_kg"]
        assert row["friction_scale"] == sample.values["friction_scale"]  # exact: floats round-trip
        assert not row["diverged"] and row["error"] is None
        # measured over the six samples: moving 0.70 .. 3.08 mm, steady 0.03 .. 0.20 mm
        assert 0.0 < row["max_position_error_moving_m"] < 8e-3
        assert 0.0 <= row["max_position_error_steady_m"] < 0.5e-3
        assert row["sim_time_s"] == pytest.approx(1.264, abs=0.01)
        assert "series" not in row and "t_s" not in row  # workers return the row only
    # the heavier carriages track worse: the variations reach the plant
    by_mass = sorted(rows, key=lambda r: r["carriage_mass_kg"])
    assert by_mass[-1]["max_position_error_moving_m"] > by_mass[0]["max_position_error_moving_m"]
    summary = (out / SUMMARY_FILE).read_text()
    assert "## Pass rates" in summary and "all bars" in summary and "## Worst" in summary
    assert f"![errors]({FIGURE_FILE})" in summary
    assert (out / FIGURE_FILE).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # a worker row is exactly what the same sample gives in this process
    local = run_sample(build_tasks(spec)[2])
    assert sweep_helpers.deterministic([local]) == sweep_helpers.deterministic([rows[2]])


def test_local_and_dask_give_identical_rows_for_identical_seeds(
    tmp_path: Path, scenario_file: Path, dask_scheduler: str
) -> None:
    spec = mc_spec(scenario_file, samples=4, duration_s=ORCHESTRATION_S)
    local = run_sweep(spec, tmp_path / "local", engine="local", workers=2, progress=False, summary=False)
    dask = run_sweep(
        spec, tmp_path / "dask", engine="dask", scheduler=dask_scheduler, progress=False, summary=False
    )
    assert sweep_helpers.deterministic(local.rows) == sweep_helpers.deterministic(dask.rows)
    assert len({r["max_position_error_moving_m"] for r in local.rows}) == 4  # the samples differ


def test_a_failed_sample_is_a_row_with_its_error_never_a_lost_sweep(
    tmp_path: Path, scenario_file: Path
) -> None:
    spec = parse_spec(
        {"name": "supply", "scenario": str(scenario_file), "grid": {"supply_pressure_bar": [1.5, 7.0]}}
    )
    result = run_sweep(spec, tmp_path / "out", workers=2, progress=False)
    bad, good = result.rows
    assert "Error: " in bad["error"] and "holding z = -0.33 m" in bad["error"]  # the run's own message
    assert math.isnan(bad["max_position_error_moving_m"])
    assert good["error"] is None and good["max_position_error_moving_m"] < 0.9e-3  # measured 0.31 mm
    summary = (tmp_path / "out" / SUMMARY_FILE).read_text()
    assert "1 failed" in summary and "| error: " in summary
    assert "**1 / 2 (50.0 %)**" in summary


def test_a_killed_worker_keeps_the_finished_rows_and_resume_runs_only_the_missing(
    tmp_path: Path, scenario_file: Path
) -> None:
    spec = mc_spec(scenario_file, duration_s=ORCHESTRATION_S)
    out, log = tmp_path / "out", tmp_path / "executions.log"
    with pytest.raises(SweepInterrupted, match="--resume"):
        run_sweep(spec, out, workers=1, run_fn=functools.partial(sweep_helpers.dying_run, str(log), 3))
    first = sweep_helpers.executions(log)
    assert first[:4] == [0, 1, 2, 3]  # one worker: in order, until the worker dies on sample 3
    kept = [int(line.split(",")[0]) for line in (out / CSV_FILE).read_text().splitlines()[1:]]
    assert kept == [0, 1, 2]  # every row finished before the worker died is kept
    assert not (out / PARQUET_FILE).exists() and not (out / SUMMARY_FILE).exists()
    # a kill while writing leaves half a line: it is dropped on resume
    with (out / CSV_FILE).open("a") as fh:
        fh.write("5,16,30.0,1.2")
    log.unlink()
    result = run_sweep(
        spec, out, workers=2, resume=True, run_fn=functools.partial(sweep_helpers.counting_run, str(log))
    )
    second = sweep_helpers.executions(log)
    assert sorted(second) == sorted(set(range(6)) - set(kept))  # each missing sample once, nothing redone
    assert result.executed == len(second)
    assert [r["sample"] for r in read_rows(out / PARQUET_FILE)] == list(range(6))
    assert (out / SUMMARY_FILE).exists()


def test_stop_after_n_rows_then_resume_completes_without_redoing(tmp_path: Path, scenario_file: Path) -> None:
    spec = mc_spec(scenario_file, duration_s=ORCHESTRATION_S)
    out, log = tmp_path / "out", tmp_path / "executions.log"
    run = functools.partial(sweep_helpers.counting_run, str(log))
    with pytest.raises(SweepInterrupted, match="stopped after 2 rows"):
        run_sweep(spec, out, workers=2, run_fn=run, stop_after=2)
    kept = {int(line.split(",")[0]) for line in (out / CSV_FILE).read_text().splitlines()[1:]}
    assert len(kept) == 2
    before = len(sweep_helpers.executions(log))
    result = run_sweep(spec, out, workers=2, run_fn=run, resume=True)
    again = sweep_helpers.executions(log)[before:]
    assert sorted(again) == sorted(set(range(6)) - kept)
    assert result.executed == 4 and len(result.rows) == 6
    # resuming a complete sweep runs nothing
    done = run_sweep(spec, out, workers=2, run_fn=run, resume=True)
    assert done.executed == 0 and len(sweep_helpers.executions(log)) == before + 4
    assert sweep_helpers.deterministic(done.rows) == sweep_helpers.deterministic(result.rows)


def test_results_folder_is_protected(tmp_path: Path, scenario_file: Path) -> None:
    spec = mc_spec(scenario_file, samples=2, duration_s=ORCHESTRATION_S)
    out = tmp_path / "out"
    run_sweep(spec, out, workers=1, progress=False, summary=False)
    with pytest.raises(StoreError, match="already holds sweep results"):
        run_sweep(spec, out, workers=1)
    other = mc_spec(scenario_file, samples=3, duration_s=ORCHESTRATION_S)
    with pytest.raises(StoreError, match="different sweep"):
        run_sweep(other, out, workers=1, resume=True)
    with pytest.raises(StoreError, match="no sweep to resume"):
        run_sweep(spec, tmp_path / "empty", workers=1, resume=True)
    assert (out / SPEC_FILE).exists() and not (tmp_path / "empty" / SPEC_FILE).exists()


def test_dask_sample_that_keeps_killing_its_worker_becomes_an_error_row(
    tmp_path: Path, scenario_file: Path, dask_scheduler: str
) -> None:
    """A sample that kills its Dask workers becomes a row with the scheduler's verdict.

    Dask reschedules a task whose worker died; when it has killed workers too often the sample is a row with
    the scheduler's verdict, and every other sample still has its result. The module's scheduler allows one
    retry (:func:`dask_scheduler`).
    """
    spec = mc_spec(scenario_file, samples=3, duration_s=ORCHESTRATION_S)
    log = tmp_path / "executions.log"
    run = functools.partial(sweep_helpers.dying_run, str(log), 1)
    result = run_sweep(
        spec, tmp_path / "out", engine="dask", scheduler=dask_scheduler, run_fn=run, progress=False
    )
    rows = {r["sample"]: r for r in result.rows}
    assert sorted(rows) == [0, 1, 2]
    assert "KilledWorker" in rows[1]["error"]
    assert rows[0]["error"] is None and rows[2]["error"] is None
    assert sweep_helpers.executions(log).count(1) == 2  # it was retried (once, as allowed) before the verdict
