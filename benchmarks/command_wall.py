"""The command as a user runs it: ``pam-axis run nominal --out DIR`` timed as a whole, filled kernel cache.

Run from the repository root::

    python -m benchmarks.command_wall            # 5 runs of each command, then one profiled run
    python -m benchmarks.command_wall --quick    # 1 run of each, a 0.5 s scenario, no profile

Each case is a fresh process started as ``python -m pam_axis ...`` from an empty working folder, timed from
start to exit (wall) and by the CPU time the operating system charges it (user + system); the median of the
repeats is quoted, with the machine's load average (a shared machine's load stretches the wall times). A
warm-up run first fills the kernel cache, so no case compiles. The cases:

- ``python -c pass``: Python's own start-up, the floor of every command;
- ``run nominal --out DIR``: the whole nominal scenario (10.8 s simulated) with its four result files;
- ``run nominal --mass-kg -1`` and ``identify dynamics REC.csv --out DIR --workers 0``: refused command lines
  (exit 2), which must not pay for importing MuJoCo, numba, SciPy or Rerun.

The profile is one more run of ``run nominal --out DIR`` under :mod:`cProfile`: the cumulative time of the
imports, of preparing the scenario, of the closed loop (model build, kernels loaded from the cache, the run),
of writing the result files and, among them, of drawing ``figure.png``; profiled times run slower than plain
ones. The CPU time of each phase, unprofiled, is measured in a fresh process that does what ``run`` does
(median of three), with the kernels it loads from numba's cache and the CPU time of each load.
``--before FILE.json`` adds the rows of an earlier run of this script (e.g. on the previous commit) to the
table, for a before/after comparison on one machine. ``--against PYTHON`` times another checkout's commands
by the Python of its environment, each right before the same command here: a before/after comparison under
the same machine load (a shared machine's load changes from minute to minute). The figure process of ``run``
(:mod:`pam_axis.scenarios.outputs.figure_process`) is counted in the command's CPU time (it is waited for).
"""

from __future__ import annotations

import argparse
import json
import os
import pstats
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.common import add_comparison_args, add_output_args, fmt, machine_info, report

REPO = Path(__file__).resolve().parent.parent

#: The profile's rows: label -> the function (file name ending, function name) whose cumulative time it is.
PROFILE_ROWS = {
    "prepare (scenario, plant parameters)": ("closed_loop/runner.py", "prepare"),
    "closed loop": ("closed_loop/runner.py", "run_prepared"),
    "result files": ("outputs/results.py", "write_run"),
    "figure.png (drawn in this process)": ("outputs/figure.py", "plot_run"),
    "figure.png (sent to the figure process, waited for)": ("outputs/figure_process.py", "draw"),
}


#: One run's phases in a fresh process, by the CPU time each takes (what a loaded machine stretches least).
PHASES_CHILD = """
import json, sys, time
clock = time.process_time
t0 = clock()
from pam_axis.scenarios.cli import run
from pam_axis.scenarios.closed_loop.runner import prepare, run_prepared
from pam_axis.scenarios.schema.scenario import ParameterFiles, dump_scenario, resolve_source
t1 = clock()
from numba.core import caching  # imported by the runner already: the kernels loaded from the cache, timed
loads = []
_load_overload = caching.Cache.load_overload
def load_overload(self, sig, target_context):
    start = clock()
    found = _load_overload(self, sig, target_context)
    loads.append((self._py_func.__module__ + "." + self._py_func.__qualname__, clock() - start))
    return found
caching.Cache.load_overload = load_overload
from pam_axis.scenarios.outputs import figure
t2 = clock()
prepared = prepare(resolve_source(sys.argv[1], ParameterFiles()))
result = run_prepared(prepared)
t3 = clock()
from pam_axis.scenarios.outputs.results import write_run
write_run("out", series=result.series, metrics=result.metrics, scenario_toml=dump_scenario(prepared.scenario),
          figure=None)
t4 = clock()
figure.plot_run(result.series, "figure.png", title="nominal", events=result.events)
t5 = clock()
print(json.dumps({"imports (cli, runner)": t1 - t0, "imports (matplotlib)": t2 - t1,
                  "prepare and closed loop": t3 - t2, "result files without the figure": t4 - t3,
                  "figure.png": t5 - t4,
                  "kernels loaded": [name for name, _ in loads], "kernel load CPU s": [s for _, s in loads]}))
"""


def phase_cpu(scenario: str = "nominal") -> dict[str, float]:
    """One fresh process doing what ``run`` does, phase by phase: the CPU time of each, s."""
    with tempfile.TemporaryDirectory(prefix="pam-axis-command-") as tmp:
        proc = subprocess.run(
            [sys.executable, "-c", PHASES_CHILD, scenario],
            cwd=tmp,
            env=_env(),
            capture_output=True,
            text=True,
            timeout=600,
            check=False,
        )
    if proc.returncode != 0:
        raise RuntimeError(f"phase child failed ({proc.returncode}): {proc.stderr.strip()[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _cases(quick: bool) -> dict[str, list[str]]:
    duration = ["--duration-s", "0.5"] if quick else []
    return {
        "python -c pass": ["-c", "pass"],
        "run nominal --out DIR": ["-m", "pam_axis", "run", "nominal", "--out", "out", *duration],
        "run nominal --mass-kg -1 (refused)": ["-m", "pam_axis", "run", "nominal", "--mass-kg", "-1"],
        "identify dynamics --workers 0 (refused)": [
            "-m",
            "pam_axis",
            "identify",
            "dynamics",
            "rec.csv",
            "--out",
            "fit",
            "--workers",
            "0",
        ],
    }


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    return env


#: ``python -m MODULE ARGS`` as the command runs it, and at its exit the CPU time of this process alone (not
#: of the processes it waited for) written to the file named by :data:`OWN_CPU_ENV`.
OWN_CPU_WRAPPER = """
import atexit, os, resource, runpy, sys
def _own():
    r = resource.getrusage(resource.RUSAGE_SELF)
    with open(os.environ["PAM_AXIS_BENCH_OWN_CPU"], "w") as fh:
        fh.write(repr(r.ru_utime + r.ru_stime))
atexit.register(_own)
sys.argv = sys.argv[1:]
runpy.run_module(sys.argv[0], run_name="__main__", alter_sys=True)
"""
OWN_CPU_ENV = "PAM_AXIS_BENCH_OWN_CPU"


def time_command(args: Sequence[str], python: str = sys.executable) -> tuple[float, float, int, float]:
    """One fresh process ``python ARGS`` in an empty folder: wall and CPU time (user + system), exit code.

    The CPU time is that of the process and of the processes it waited for (the figure process); the last
    item is the CPU time of the process alone (the whole one where ``ARGS`` is not ``-m MODULE ...``, which
    runs through :data:`OWN_CPU_WRAPPER`).
    """
    with tempfile.TemporaryDirectory(prefix="pam-axis-command-") as tmp:
        own_file = Path(tmp) / "own-cpu"
        env = {**_env(), OWN_CPU_ENV: str(own_file)}
        command = ["-c", OWN_CPU_WRAPPER, *args[1:]] if args[0] == "-m" else list(args)
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        proc = subprocess.run(
            [python, *command],
            cwd=tmp,
            env=env,
            capture_output=True,
            text=True,
            timeout=600,
            check=False,
        )
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        own = float(own_file.read_text()) if own_file.is_file() else cpu
    if proc.returncode not in (0, 2):
        raise RuntimeError(f"{' '.join(args)} failed ({proc.returncode}): {proc.stderr.strip()[-2000:]}")
    return wall, cpu, proc.returncode, own


def profile_run(args: Sequence[str]) -> dict[str, float]:
    """One run of ``python ARGS`` (``-m pam_axis ...``) under cProfile: :data:`PROFILE_ROWS`, s."""
    with tempfile.TemporaryDirectory(prefix="pam-axis-command-") as tmp:
        out = Path(tmp) / "run.prof"
        command = [sys.executable, "-m", "cProfile", "-o", str(out), *args]
        proc = subprocess.run(
            command, cwd=tmp, env=_env(), capture_output=True, text=True, timeout=600, check=False
        )
        if proc.returncode != 0:
            raise RuntimeError(f"profiled run failed ({proc.returncode}): {proc.stderr.strip()[-2000:]}")
        stats = pstats.Stats(str(out)).stats  # type: ignore[attr-defined]
    rows = {"total": max(cum for (_, _, _, cum, _) in stats.values())}
    imports = [
        cum
        for (file, _, name), (_, _, _, cum, _) in stats.items()
        if name == "_find_and_load" and "importlib" in file
    ]
    rows["imports (all, also those inside the phases below)"] = max(imports, default=float("nan"))
    for label, (suffix, function) in PROFILE_ROWS.items():
        found = [
            cum
            for (file, _, name), (_, _, _, cum, _) in stats.items()
            if name == function and file.endswith(suffix)
        ]
        if found:  # a path the run did not take (the figure drawn here or by the figure process) has no row
            rows[label] = max(found)
    return rows


def _rows(
    samples: dict[str, list[tuple[float, float, int, float]]], label: str | None = None
) -> list[dict[str, Any]]:
    rows = []
    for name, runs in samples.items():
        rows.append({
            **({"code": label} if label is not None else {}),
            "command": name,
            "repeats": len(runs),
            "wall_median_s": float(np.median([r[0] for r in runs])),
            "wall_min_s": float(np.min([r[0] for r in runs])),
            "cpu_median_s": float(np.median([r[1] for r in runs])),
            "own_cpu_median_s": float(np.median([r[3] for r in runs])),
            "exit_code": runs[0][2],
        })  # fmt: skip
    return rows


def measure(quick: bool, repeats: int, against: tuple[str, str] | None = None) -> dict[str, Any]:
    """Warm up, time every case ``repeats`` times (interleaved), profile one run; medians.

    ``against``: (label, Python) of another checkout whose commands are timed too, each right before the
    same command of this one (so that a changing machine load falls on both alike); no profile of it.
    """
    cases = _cases(quick)
    load_before = os.getloadavg()[0]
    pythons = [sys.executable] + ([against[1]] if against else [])
    for python in pythons:
        time_command(cases["run nominal --out DIR"], python)  # fills the kernel cache if it is empty
    samples: dict[str, list[tuple[float, float, int, float]]] = {name: [] for name in cases}
    other: dict[str, list[tuple[float, float, int, float]]] = {name: [] for name in cases}
    for _ in range(repeats):
        for name, args in cases.items():
            if against:
                other[name].append(time_command(args, against[1]))
            samples[name].append(time_command(args))
    rows = _rows(other, against[0]) + _rows(samples) if against else _rows(samples)
    profile = None if quick else profile_run(cases["run nominal --out DIR"])
    phase_runs = [phase_cpu() for _ in range(1 if quick else 3)]
    loads = phase_runs[0]
    phases = {
        k: float(np.median([p[k] for p in phase_runs])) for k in phase_runs[0] if not k.startswith("kernel")
    }
    kernels = {
        "loaded": loads["kernels loaded"],
        "cpu_s_median": [
            float(np.median([p["kernel load CPU s"][i] for p in phase_runs]))
            for i in range(len(loads["kernels loaded"]))
        ],
    }
    return {
        "rows": rows,
        "profile_s": profile,
        "phases_cpu_s": phases,
        "kernels_loaded": kernels,
        "load_average_1min": [load_before, os.getloadavg()[0]],
    }


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark, print the table, write JSON and markdown."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one run of each, a 0.5 s scenario, no profile")
    parser.add_argument("--repeats", type=int, default=5, help="runs per command (default 5)")
    add_comparison_args(
        parser, "also time another checkout's commands (the Python of its environment), interleaved"
    )
    add_output_args(parser, "command_wall")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")
    repeats = 1 if args.quick else args.repeats
    results = measure(args.quick, repeats, (args.against_label, args.against) if args.against else None)
    results["label"] = args.label
    runs = [results]
    if args.before is not None:
        runs.insert(0, json.loads(args.before.read_text())["results"])
    headers = [
        "code",
        "command",
        "exit",
        "wall median [s]",
        "wall min [s]",
        "CPU median [s]",
        "CPU of the process alone, median [s]",
        "runs",
    ]
    table = [
        [
            r.get("code", run["label"]),
            r["command"],
            str(r["exit_code"]),
            fmt(r["wall_median_s"], ".2f"),
            fmt(r["wall_min_s"], ".2f"),
            fmt(r["cpu_median_s"], ".2f"),
            fmt(r.get("own_cpu_median_s", float("nan")), ".2f"),
            str(r["repeats"]),
        ]
        for run in runs
        for r in run["rows"]
    ]
    lines = []
    for run in runs:
        if "load_average_1min" in run:
            start, end = run["load_average_1min"]
            codes = " and ".join(dict.fromkeys(r.get("code", run["label"]) for r in run["rows"]))
            lines.append(
                f"- {codes}: 1-minute load average {start:.1f} at the start, {end:.1f} at the end "
                f"({machine_info()['nproc']} CPUs); wall times grow with it, CPU times much less."
            )
        if run.get("phases_cpu_s"):
            parts = "; ".join(f"{k} {v:.2f} s" for k, v in run["phases_cpu_s"].items())
            lines.append(f"- CPU time by phase of a nominal run, fresh process ({run['label']}): {parts}.")
        if run.get("kernels_loaded"):
            k = run["kernels_loaded"]
            names = sorted({name.rsplit(".", 1)[0] for name in k["loaded"]})
            lines.append(
                f"- kernels loaded from the cache by a nominal run ({run['label']}): {len(k['loaded'])} "
                f"specialisations, {sum(k['cpu_s_median']):.2f} s CPU in all, the first "
                f"{k['cpu_s_median'][0]:.2f} s (it also initialises numba's compiler context); modules: "
                f"{', '.join(names)}."
            )
        if run.get("profile_s"):
            parts = "; ".join(f"{k} {v:.2f} s" for k, v in run["profile_s"].items())
            lines.append(f"- profile of one `run nominal --out DIR` ({run['label']}, cProfile): {parts}.")
    report(args, machine_info(), headers, table, "\n".join(lines), results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
