"""Module-level (picklable) functions that sweep tests send to worker processes."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

from pam_axis.scenarios.sweeps.run import TIMING_COLUMNS, SampleTask, run_sample


def square_in_worker(x: int) -> dict[str, Any]:
    """Square x, with the worker's pid and whether the twin's MuJoCo callbacks are installed there."""
    from pam_axis.twin.actuators import callbacks

    return {"square": x * x, "pid": os.getpid(), "callbacks": callbacks.is_installed()}


def _log(path: str, index: int) -> None:
    with Path(path).open("a", encoding="utf-8") as fh:
        fh.write(f"{index}\n")
        fh.flush()


def counting_run(log_path: str, task: SampleTask) -> dict[str, Any]:
    """Run the real sample, each execution logged (one line with the sample index) to ``log_path``."""
    _log(log_path, task.sample.index)
    return run_sample(task)


def dying_run(log_path: str, die_at: int, task: SampleTask) -> dict[str, Any]:
    """Like :func:`counting_run`, but the worker process exits hard on sample ``die_at`` (a killed worker)."""
    _log(log_path, task.sample.index)
    if task.sample.index == die_at:
        os._exit(3)
    return run_sample(task)


def executions(log_path: str | Path) -> list[int]:
    """Sample indices logged by :func:`counting_run` / :func:`dying_run`, in order."""
    path = Path(log_path)
    return [int(x) for x in path.read_text().split()] if path.exists() else []


def deterministic(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Return the rows without their wall-clock columns, NaN as a string so that equal rows compare equal."""
    return [
        {
            k: ("nan" if isinstance(v, float) and math.isnan(v) else v)
            for k, v in r.items()
            if k not in TIMING_COLUMNS
        }
        for r in rows
    ]
