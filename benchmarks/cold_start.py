"""Start-up of a run on an empty and on a filled kernel cache: what a fresh install's first run waits for.

Run from the repository root::

    python -m benchmarks.cold_start              # paper and rti controllers, cold once, warm 3 times each
    python -m benchmarks.cold_start --quick      # paper, warm only (the default cache), no cold compile

Each case is a fresh Python process that imports the closed-loop runner, prepares the nominal scenario, loads
the twin's native callbacks (:func:`pam_axis.twin.actuators.callbacks.callbacks_of`), builds the controller
(:func:`pam_axis.control.methods.make_controller`) and runs the whole scenario, timing each phase. ``cold``
points ``NUMBA_CACHE_DIR`` at an empty folder, so every compiled kernel is compiled and written there;
``warm`` runs again on that folder and loads them. Every phase is timed by the wall clock and by the CPU time
of the process (``time.process_time``; what a loaded machine stretches least). The difference is the one-time
compile cost that a fresh install pays on its first run of a controller (the cache is keyed on the kernels'
sources, so it is paid again only after those change). A cold case also reports the CPU time numba spent
compiling, per module (:class:`pam_axis._kernel_cache.CompileLog`): where the compile time goes. The phases
come in the order of a run (:func:`pam_axis.scenarios.closed_loop.runner.run_prepared` builds the controller
before the twin); a cold start compiles the twin's callbacks and the sample kernels in a background process
meanwhile (:mod:`pam_axis.control.background`), whose CPU time the phase that waited for it includes; the CPU
of the run's process alone is given beside. ``--against PYTHON`` measures another checkout too, by the Python
of its environment, method by method right before this one: a before/after comparison under one machine
load.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.common import (
    add_comparison_args,
    add_output_args,
    fmt,
    machine_info,
    report,
)

REPO = Path(__file__).resolve().parent.parent
METHODS = ("paper", "rti")
PHASES = ("import", "prepare", "controller", "twin kernels", "run")

CHILD = """
import json, os, sys, time
def cpu_now():
    t = os.times()  # this process and its children that it has waited for (a compile worker)
    return t.user + t.system + t.children_user + t.children_system
wall, cpu = [time.perf_counter()], [cpu_now()]
def mark():
    wall.append(time.perf_counter())
    cpu.append(cpu_now())
from pam_axis import _kernel_cache
from pam_axis.control.methods import make_controller
from pam_axis.scenarios.closed_loop.runner import prepare, run_prepared
from pam_axis.scenarios.schema.scenario import resolve_source
from pam_axis.twin.actuators import callbacks
mark()
prepared = prepare(resolve_source("nominal"), controller={"method": sys.argv[1]})
mark()
make_controller(prepared.config, prepared.reference, prepared.model)
mark()
callbacks.callbacks_of("native")
mark()
result = run_prepared(prepared)
mark()
assert not result.diverged, result.error
phases = ("import", "prepare", "controller", "twin kernels", "run")
print(json.dumps({**{p: wall[i + 1] - wall[i] for i, p in enumerate(phases)},
                  "cpu_s": {p: cpu[i + 1] - cpu[i] for i, p in enumerate(phases)},
                  "compile_cpu_s": _kernel_cache.COMPILE_SECONDS, "own_cpu_s": time.process_time()}))
"""


def run_child(method: str, cache_dir: Path | None, python: str = sys.executable) -> dict[str, Any]:
    """One fresh process (``cache_dir``: the kernel cache to use; None: the default); its phase times, s.

    ``compile_cpu_s``: the CPU time of the kernels it compiled, per module
    (:data:`pam_axis._kernel_cache.COMPILE_SECONDS`; empty on a filled cache).
    """
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    if cache_dir is None:
        env.pop("NUMBA_CACHE_DIR", None)
    else:
        env["NUMBA_CACHE_DIR"] = str(cache_dir)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(
        [python, "-P", "-c", CHILD, method],  # -P: the checkout of that Python, not the folder here
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
        check=False,
    )
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise RuntimeError(
            f"{method} start-up child failed ({proc.returncode}): {proc.stderr.strip()[-2000:]}"
        )
    found = json.loads(proc.stdout.strip().splitlines()[-1])
    found["process_wall_s"] = wall
    found["process_cpu_s"] = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return found


def measure(
    methods: Sequence[str], warm_repeats: int, cold: bool, codes: Sequence[tuple[str, str]]
) -> list[dict[str, Any]]:
    """Per method and code: the cold run (if asked) on a fresh cache, then the warm runs on it; medians.

    ``codes``: (label, Python interpreter) of each checkout to measure, one after the other per method (so
    that a changing machine load falls on both alike).
    """
    rows = []
    for method in methods:
        for code, python in codes:
            with tempfile.TemporaryDirectory(prefix="pam-axis-kernels-") as tmp:
                cache = Path(tmp) if cold else None
                cases = {"cold": [run_child(method, cache, python)]} if cold else {}
                cases["warm"] = [run_child(method, cache, python) for _ in range(warm_repeats)]
            rows.extend(_summary(code, method, cases))
    return rows


def _summary(code: str, method: str, cases: dict[str, list[dict[str, Any]]]) -> list[dict[str, Any]]:
    rows = []
    for case, runs in cases.items():
        rows.append({
            "code": code,
            "method": method,
            "case": case,
            "repeats": len(runs),
            "phases_s": {p: float(np.median([r[p] for r in runs])) for p in PHASES},
            "total_s": float(np.median([sum(r[p] for p in PHASES) for r in runs])),
            "cpu_s": {p: float(np.median([r["cpu_s"][p] for r in runs])) for p in PHASES},
            "cpu_total_s": float(np.median([sum(r["cpu_s"].values()) for r in runs])),
            "process_wall_s": float(np.median([r["process_wall_s"] for r in runs])),
            "process_cpu_s": float(np.median([r["process_cpu_s"] for r in runs])),
            "own_cpu_s": float(np.median([r["own_cpu_s"] for r in runs])),
            "compile_cpu_s": runs[0]["compile_cpu_s"],
        })  # fmt: skip
    return rows


def notes(run: dict[str, Any]) -> list[str]:
    """Write the lines below the table for one run of this script: load, cold less warm, compile by module."""
    start, end = run["load_average_1min"]
    codes = list(dict.fromkeys(r.get("code", run["label"]) for r in run["rows"]))
    lines = [
        f"- {' and '.join(codes)}: 1-minute load average {start:.1f} at the start, {end:.1f} at the end "
        f"({machine_info()['nproc']} CPUs): wall times stretch with the load; the CPU times (user + system, "
        "with the processes it waited for) much less."
    ]
    by = {(r.get("code", run["label"]), r["method"], r["case"]): r for r in run["rows"]}
    for code, method in ((c, m) for m in METHODS for c in codes):
        if (code, method, "cold") not in by:
            continue
        cold, warm = by[(code, method, "cold")], by.get((code, method, "warm"))
        if warm is not None:
            extra = cold["process_wall_s"] - warm["process_wall_s"]
            extra_cpu = cold["process_cpu_s"] - warm["process_cpu_s"]
            lines.append(
                f"  {code}, {method}: the first run on an empty kernel cache takes {extra:.1f} s longer than "
                f"on a filled one, {extra_cpu:.1f} s more CPU (compiling and caching the twin's callbacks "
                "and the controller's kernels)."
            )
        top = sorted(cold["compile_cpu_s"].items(), key=lambda kv: -kv[1])
        parts = ", ".join(f"{module} {seconds:.1f}" for module, seconds in top if seconds >= 0.05)
        lines.append(
            f"  {code}, {method}: CPU s compiling in the run's own process, by module (its kernels without "
            f"those they call; {sum(cold['compile_cpu_s'].values()):.1f} in all): {parts or 'none'}."
        )
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark, print the table, write JSON and markdown."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="paper only, warm only, one repeat")
    parser.add_argument("--repeats", type=int, default=3, help="warm runs per method (default 3)")
    add_comparison_args(
        parser, "also measure another checkout, by the Python of its environment, interleaved with this one"
    )
    add_output_args(parser, "cold_start")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")
    methods, repeats, cold = (("paper",), 1, False) if args.quick else (METHODS, args.repeats, True)
    load = [os.getloadavg()[0]]
    codes = [(args.against_label, args.against)] if args.against else []
    rows = measure(methods, repeats, cold, [*codes, (args.label, sys.executable)])
    load.append(os.getloadavg()[0])
    results = {"label": args.label, "rows": rows, "load_average_1min": load}
    runs = [results]
    if args.before is not None:
        runs.insert(0, json.loads(args.before.read_text())["results"])
    headers = [
        "code",
        "controller",
        "kernel cache",
        *(f"{p} wall / CPU [s]" for p in PHASES),
        "phases wall / CPU [s]",
        "process wall / CPU [s]",
        "CPU of the run's process alone [s]",
    ]
    table = [
        [
            r.get("code", run["label"]),
            r["method"],
            "empty" if r["case"] == "cold" else "filled",
            *(f"{fmt(r['phases_s'][p], '.2f')} / {fmt(r['cpu_s'][p], '.2f')}" for p in PHASES),
            f"{fmt(r['total_s'], '.2f')} / {fmt(r['cpu_total_s'], '.2f')}",
            f"{fmt(r['process_wall_s'], '.2f')} / {fmt(r['process_cpu_s'], '.2f')}",
            fmt(r.get("own_cpu_s", float("nan")), ".2f"),
        ]
        for run in runs
        for r in run["rows"]
    ]
    lines = [line for run in runs for line in notes(run)]
    lines.append(
        "- process: the whole child process from the parent's side (interpreter start and exit included; "
        "CPU of it and of every process it waited for). The CPU of the run's process alone leaves out the "
        "background compile process: on an idle 2-CPU machine that is the wall time's floor."
    )
    report(args, machine_info(), headers, table, "\n".join(lines), results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
