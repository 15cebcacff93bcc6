"""``pam-axis sweep SPEC.toml``: run a robustness sweep (:mod:`~pam_axis.scenarios.sweeps.run`).

Everything is checked before anything is run or written: a bad spec (unknown variation, negative mass, empty
grid, ...), a results folder that already holds results (without ``--resume``) or another sweep's results,
or an engine that cannot start gives a one-line error and exit code 2. The sweep itself exits 0 when every
sample has its row (failed samples are rows with their error), 1 when it was interrupted (the finished rows
are kept; ``--resume`` completes them).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import re
import time
from pathlib import Path
from typing import Any

from pam_axis.errors import InputError, input_context
from pam_axis.limits import MAX_SIM_TIME_S, check_workers
from pam_axis.scenarios.cli.main import EXIT_OK
from pam_axis.scenarios.engines import ENGINES
from pam_axis.scenarios.schema.scenario import MIN_DURATION_S, ParameterFiles
from pam_axis.scenarios.sweeps.spec import load_spec


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Declare the arguments of ``pam-axis sweep``."""
    p.description = (
        "Run one base scenario over the plant/controller variations of SPEC.toml, in parallel; "
        "writes DIR/results.csv, DIR/results.parquet, DIR/summary.md and DIR/summary.png."
    )
    p.add_argument(
        "spec",
        metavar="SPEC.toml",
        help="sweep spec file, or the name of a shipped spec (scenarios/builtin/sweeps/)",
    )
    p.add_argument(
        "--workers", type=int, default=None, metavar="N", help="worker processes (default: one per core)"
    )
    p.add_argument(
        "--engine", choices=ENGINES, default="local", help="local process pool or Dask (default: local)"
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="Dask scheduler address, e.g. tcp://host:8786 (default with --engine dask: a local cluster)",
    )
    p.add_argument(
        "--out", metavar="DIR", default=None, help="results folder (default: runs/sweep-<name>-<time>/)"
    )
    p.add_argument(
        "--resume", action="store_true", help="complete the results in --out DIR: run only missing samples"
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace a previous sweep's results in --out DIR; they stay until the new sweep is complete",
    )
    p.add_argument(
        "--duration-s",
        type=float,
        default=None,
        metavar="T",
        help="override the run duration of every sample, s",
    )
    p.add_argument(
        "--plant", metavar="FILE.toml", help="plant parameter file of the base scenario's twin (partial ok)"
    )
    p.add_argument(
        "--controller-model", metavar="FILE.toml", help="parameter file of the controller's nominal model"
    )
    p.set_defaults(handler=handle)


#: What a Dask scheduler address looks like: ``tcp://host:8786`` (also tls, ws, wss, ucx, inproc).
SCHEDULER_PATTERN = re.compile(r"(tcp|tls|ws|wss|ucx|inproc)://[A-Za-z0-9_.:\[\]-]+(:[0-9]{1,5})?/?")


def _check_args(args: argparse.Namespace) -> None:
    for flag, value in (("--plant", args.plant), ("--controller-model", args.controller_model)):
        if value is not None and not Path(value).is_file():
            raise InputError(f"{flag} {value}: no such parameter file")
    check_workers(args.workers, args.engine, args.scheduler)
    if args.scheduler is not None and args.engine != "dask":
        raise InputError("--scheduler needs --engine dask")
    if args.scheduler is not None and SCHEDULER_PATTERN.fullmatch(args.scheduler) is None:
        raise InputError(f"--scheduler {args.scheduler!r} is not a scheduler address such as tcp://host:8786")
    if args.out is not None and not str(args.out).strip():
        raise InputError("--out is empty: name a folder (or leave --out out for runs/sweep-<name>-<time>/)")
    if args.resume and args.out is None:
        raise InputError("--resume needs --out DIR (the folder of the sweep to complete)")
    if args.resume and args.overwrite:
        raise InputError("--resume and --overwrite: choose one (complete the results, or replace them)")
    if args.duration_s is not None and not MIN_DURATION_S <= args.duration_s <= MAX_SIM_TIME_S:
        raise InputError(
            f"--duration-s = {args.duration_s} is out of range: "
            f"must be {MIN_DURATION_S:g}..{MAX_SIM_TIME_S:g} s"
        )


def handle(args: argparse.Namespace) -> int:
    """Run the sweep; returns the exit code."""
    _check_args(args)  # before the simulation's modules are imported: a bad command line is refused at once
    with input_context(args.spec):  # the spec file too
        spec = load_spec(args.spec)
        if args.duration_s is not None:
            spec = dataclasses.replace(spec, duration_s=args.duration_s)
    from pam_axis.atomic import reserve
    from pam_axis.scenarios.sweeps.run import SweepInterrupted, build_tasks, run_sweep
    from pam_axis.scenarios.sweeps.store import CSV_FILE, PARQUET_FILE, SPEC_FILE, ResultsStore
    from pam_axis.scenarios.sweeps.summary import FIGURE_FILE, SUMMARY_FILE, failed, pass_rates

    with input_context(args.spec):
        files = ParameterFiles(plant=args.plant, controller_model=args.controller_model)
        tasks = build_tasks(spec, files=files)
    out = Path(args.out) if args.out else Path("runs") / f"sweep-{spec.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    existing = "keep" if args.resume else "replace" if args.overwrite else "refuse"
    if existing == "refuse" and any(os.path.exists(Path(out) / n) for n in (SPEC_FILE, CSV_FILE)):
        ResultsStore.check_new(out)  # a previous sweep there: point to --resume and --overwrite
    files = (SPEC_FILE, CSV_FILE, PARQUET_FILE, SUMMARY_FILE, FIGURE_FILE)
    with reserve(out, existing=existing, replaceable=files) as reservation:

        def sweep_into(folder: Path) -> Any:
            return run_sweep(
                spec, folder, tasks=tasks, engine=args.engine, workers=args.workers,
                scheduler=args.scheduler, resume=args.resume,
            )  # fmt: skip

        if not args.overwrite:
            result = sweep_into(out)
        else:  # into a hidden folder next to --out that replaces the previous results once complete
            with reservation.directory() as staging:
                try:
                    result = sweep_into(staging)
                except SweepInterrupted as exc:
                    why = str(exc).split(";")[0]
                    raise SweepInterrupted(
                        f"{why}; nothing of this sweep is kept, the previous results in {out} are unchanged"
                    ) from None
    rows = result.rows
    n_all, total = pass_rates(rows)["all"]
    rate = result.executed / result.wall_time_s * 60.0 if result.wall_time_s > 0 and result.executed else 0.0
    print(f"sweep {spec.name}: {total} samples ({result.executed} run now in {result.wall_time_s:.1f} s, "
          f"{rate:.1f} samples/min, engine {args.engine})")  # fmt: skip
    print(f"passed all bars: {n_all} / {total}; failed runs: {sum(failed(r) for r in rows)}")
    print(f"results: {out / 'results.parquet'}  summary: {out / 'summary.md'}")
    return EXIT_OK
