"""Robustness sweeps: one base scenario run over many plant/controller variations, in parallel.

Each sample is an independent closed-loop run (:func:`pam_axis.scenarios.closed_loop.runner.run_scenario`) of
the base scenario with its varied plant (:mod:`pam_axis.scenarios.sweeps.variations`), its controller
overrides and its own seed. Workers return only the sample's results row (parameters + metrics + error), never
the time series. Rows are written to the results folder as they arrive
(:mod:`pam_axis.scenarios.sweeps.store`), so a killed sweep keeps every finished row and a resumed one runs
only the missing samples. A sample that diverges or raises is a row with its error, never a lost sweep. When
all samples are done, ``summary.md`` and ``summary.png`` are written
(:mod:`pam_axis.scenarios.sweeps.summary`).
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pam_axis.errors import RunError
from pam_axis.scenarios.cli.progress import ProgressBar
from pam_axis.scenarios.closed_loop.runner import prepare, run_scenario
from pam_axis.scenarios.engines import install_callbacks, open_executor
from pam_axis.scenarios.schema.scenario import ParameterFiles, Scenario, ScenarioError, resolve_source
from pam_axis.scenarios.sweeps.spec import Sample, SpecError, SweepSpec
from pam_axis.scenarios.sweeps.store import ResultsStore, StoreError
from pam_axis.scenarios.sweeps.variations import VARIATIONS, apply_controller, apply_variations
from pam_axis.twin.params import PlantParameters

#: The metrics of a run (``pam_axis.scenarios.outputs.metrics.compute_metrics``), one column each.
METRIC_COLUMNS = (
    "max_position_error_m",
    "max_position_error_moving_m",
    "max_position_error_steady_m",
    "rms_position_error_m",
    "max_mean_pressure_error_moving_bar",
    "max_mean_pressure_error_steady_bar",
    "nmpc_step_time_median_s",
    "nmpc_step_time_p99_s",
    "nmpc_step_time_max_s",
)
#: Columns that measure wall-clock time: they differ between identical runs, everything else does not.
TIMING_COLUMNS = ("nmpc_step_time_median_s", "nmpc_step_time_p99_s", "nmpc_step_time_max_s", "wall_time_s")

_KINDS = {float: "float", int: "int", bool: "bool", str: "str"}


class SweepInterrupted(RunError):
    """The sweep stopped before every sample was done; the finished rows are kept (``--resume``)."""


@dataclass(frozen=True)
class SampleTask:
    """Everything a worker needs for one sample (small and picklable).

    Attributes
    ----------
    sample : Sample
        Index, seed and variation values.
    scenario : Scenario
        The base scenario with this sample's seed, duration and controller overrides.
    plant : PlantParameters
        The varied plant.
    """

    sample: Sample
    scenario: Scenario
    plant: PlantParameters


@dataclass(frozen=True)
class SweepResult:
    """What a sweep did: ``rows`` (all, by sample), ``executed`` (run now), ``wall_time_s`` of this run."""

    rows: list[dict[str, Any]]
    executed: int
    wall_time_s: float
    out_dir: Path


def columns_for(spec: SweepSpec) -> dict[str, str]:
    """Return the results columns of a sweep and their kinds, in file order."""
    cols = {"sample": "int", "seed": "int"}
    cols.update({name: _KINDS[VARIATIONS[name].kind] for name in spec.columns})
    cols["carriage_mass_kg"] = "float"  # the effective mass at the start of the run, also when not varied
    cols.update({name: "float" for name in METRIC_COLUMNS})
    cols.update({"sim_time_s": "float", "diverged": "bool", "error": "str", "wall_time_s": "float"})
    return cols


def load_base_scenario(spec: SweepSpec, files: ParameterFiles | None = None) -> Scenario:
    """Load the spec's base scenario: a built-in name, or a file path relative to the spec's folder.

    ``files``: command-line parameter files that replace the scenario's.
    """
    source = spec.scenario
    if source.endswith(".toml") or "/" in source:
        path = Path(source)
        source = str(path if path.is_absolute() else Path(spec.base_dir) / path)
    try:
        return resolve_source(source, files)
    except ScenarioError as exc:
        raise SpecError(f"scenario: {exc}") from None


def build_tasks(
    spec: SweepSpec, scenario: Scenario | None = None, files: ParameterFiles | None = None
) -> list[SampleTask]:
    """Every sample of ``spec`` as a task, each checked (:class:`~pam_axis.scenarios.sweeps.spec.SpecError`).

    The spec's ``duration_s`` (if given) overrides the scenario's.
    """
    scenario = load_base_scenario(spec, files) if scenario is None else scenario
    if spec.duration_s is not None:
        scenario = scenario.with_overrides(duration_s=spec.duration_s)
    try:
        nominal = prepare(scenario).plant  # plans the reference once: a bad base scenario fails here
    except ValueError as exc:
        raise SpecError(f"scenario {spec.scenario!r}: {exc}") from None
    tasks = []
    for sample in spec.samples():
        try:
            applied = apply_variations(sample.values, nominal)
            run = apply_controller(scenario, applied.controller).with_overrides(seed=sample.seed)
        except ValueError as exc:
            raise SpecError(f"sample {sample.index}: {exc}") from None
        tasks.append(SampleTask(sample=sample, scenario=run, plant=applied.plant))
    return tasks


def fingerprint(tasks: Sequence[SampleTask]) -> str:
    """SHA-256 of everything that defines the samples: each one's resolved scenario and plant parameters.

    A results folder records it, so that ``--resume`` refuses to mix rows of a changed base scenario, plant or
    controller file (their contents, not their names) with new ones.
    """
    digest = hashlib.sha256()
    for task in tasks:
        record = {"index": task.sample.index, "scenario": task.scenario.to_dict(), "plant": repr(task.plant)}
        digest.update(json.dumps(record, sort_keys=True, default=repr).encode())
    return digest.hexdigest()


def _row(task: SampleTask) -> dict[str, Any]:
    s = task.sample
    return {
        "sample": s.index,
        "seed": s.seed,
        **s.values,
        "carriage_mass_kg": task.plant.mechanics.carriage_mass,
    }


def run_sample(task: SampleTask) -> dict[str, Any]:
    """Run one sample (in a worker): its results row; a run that diverges or raises gives its error."""
    start = time.perf_counter()
    row = _row(task)
    try:
        result = run_scenario(task.scenario, plant=task.plant)
    except Exception as exc:  # the sweep records the failure, it must not lose the other samples
        row.update(diverged=False, error=f"{type(exc).__name__}: {exc}", sim_time_s=math.nan)
    else:
        metrics = result.metrics
        row.update({name: _float(metrics.get(name)) for name in METRIC_COLUMNS})
        row.update(
            diverged=bool(result.diverged), error=result.error, sim_time_s=_float(metrics.get("sim_time_s"))
        )
    row["wall_time_s"] = time.perf_counter() - start
    return row


def _float(value: Any) -> float:
    return math.nan if value is None else float(value)


def failure_row(task: SampleTask, error: str) -> dict[str, Any]:
    """Build the row of a sample whose worker failed outside the run (e.g. Dask workers killed repeatedly)."""
    return {**_row(task), "diverged": False, "error": error}


def run_sweep(
    spec: SweepSpec,
    out_dir: Path | str,
    *,
    tasks: list[SampleTask] | None = None,
    engine: str = "local",
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    run_fn: Callable[[SampleTask], Mapping[str, Any]] = run_sample,
    initializer: Callable[[], None] | None = install_callbacks,
    progress: bool | None = None,
    stop_after: int | None = None,
    summary: bool = True,
) -> SweepResult:
    """Run the missing samples of a sweep into ``out_dir`` and, once all are done, write the summary.

    Parameters
    ----------
    spec : SweepSpec
        The sweep.
    out_dir : path
        Results folder; must not hold results unless ``resume``.
    tasks : list of SampleTask, optional
        Prepared by :func:`build_tasks` (default: built here).
    engine, workers, scheduler
        See :func:`pam_axis.scenarios.engines.open_executor`.
    resume : bool
        Complete the results in ``out_dir`` (same spec): only samples without a row are run.
    run_fn : callable
        The per-sample function (module level, picklable); default :func:`run_sample`.
    initializer : callable, optional
        Run once per worker process; default installs the twin's callbacks.
    progress : bool, optional
        Draw a progress bar with ETA (default: only on a terminal).
    stop_after : int, optional
        Stop (as if killed) after this many rows were written in this run; for tests of ``--resume``.
    summary : bool
        Write ``summary.md`` / ``summary.png`` when all samples are done.

    Raises
    ------
    SweepInterrupted
        A worker process died or ``stop_after`` was reached; the finished rows are kept.
    """
    out_dir = Path(out_dir)
    tasks = build_tasks(spec) if tasks is None else tasks
    columns = columns_for(spec)
    data = {**spec.to_data(), "samples_sha256": fingerprint(tasks)}
    store: ResultsStore | None = None
    if resume:
        store = ResultsStore.open(out_dir, columns, data)
        indices = {t.sample.index for t in tasks}
        foreign = sorted(set(store.rows) - indices)
        if foreign:
            raise StoreError(
                f"{out_dir}/results.csv has rows for samples the spec does not have "
                f"({', '.join(map(str, foreign[:5]))}{', ...' if len(foreign) > 5 else ''}): "
                "it is not this sweep's results"
            )
        todo = [t for t in tasks if t.sample.index not in store.rows]
    else:
        ResultsStore.check_new(out_dir)
        todo = list(tasks)
    bar = ProgressBar(total=len(tasks), label=f"sweep {spec.name}", unit="samples", enabled=progress)
    bar.update(len(tasks) - len(todo))
    start = time.perf_counter()
    executed = 0
    try:
        if todo:
            with open_executor(
                engine, workers=workers, scheduler=scheduler, initializer=initializer, preload=(__name__,)
            ) as ex:
                if store is None:  # created once the engine runs: a failing engine leaves nothing behind
                    store = ResultsStore.create(out_dir, columns, data)
                pending: dict[Future, SampleTask] = {ex.submit(run_fn, t): t for t in todo}
                while pending:
                    done, _ = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in sorted(done, key=_failed_last):  # keep every finished row
                        task = pending.pop(fut)
                        store.append(_collect(fut, task, store, len(tasks)))
                        executed += 1
                        bar.update(len(store.rows))
                        if stop_after is not None and executed >= stop_after:
                            raise SweepInterrupted(
                                _resume_hint(store, len(tasks), f"stopped after {executed} rows")
                            )
    finally:
        if store is not None:
            store.close()
        bar.close()
    wall = time.perf_counter() - start
    assert store is not None
    store.finalise()
    rows = store.sorted_rows()
    if summary:
        from pam_axis.scenarios.sweeps.summary import write_summary

        write_summary(out_dir, spec, rows)
    return SweepResult(rows=rows, executed=executed, wall_time_s=wall, out_dir=out_dir)


def _collect(fut: Future, task: SampleTask, store: ResultsStore, total: int) -> dict[str, Any]:
    try:
        return dict(fut.result())
    except BrokenProcessPool as exc:
        raise SweepInterrupted(_resume_hint(store, total, f"a worker process died ({exc})")) from None
    except Exception as exc:  # e.g. a Dask KilledWorker: the scheduler gave up on this sample
        return failure_row(task, f"{type(exc).__name__}: {exc}")


def _resume_hint(store: ResultsStore, total: int, why: str) -> str:
    return (
        f"sweep interrupted: {why}; {len(store.rows)} of {total} samples are in {store.out_dir}: "
        "run again with --resume to complete it"
    )


def _failed_last(fut: Future) -> bool:
    return fut.exception() is not None
