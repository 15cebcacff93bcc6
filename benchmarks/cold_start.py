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
compiling, per module (:class:`pam_axis._kernel_cache.CompileLog`): where the compile time goes.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.common import (
    add_output_args,
    fmt,
    machine_info,
    report,
)

REPO = Path(__file__).resolve().parent.parent
METHODS = ("paper", "rti")
PHASES = ("import", "prepare", "twin kernels", "controller", "run")

CHILD = """
import json, sys, time
wall, cpu = [time.perf_counter()], [time.process_time()]
def mark():
    wall.append(time.perf_counter())
    cpu.append(time.process_time())
from pam_axis import _kernel_cache
from pam_axis.control.methods import make_controller
from pam_axis.scenarios.closed_loop.runner import prepare, run_prepared
from pam_axis.scenarios.schema.scenario import resolve_source
from pam_axis.twin.actuators import callbacks
mark()
prepared = prepare(resolve_source("nominal"), controller={"method": sys.argv[1]})
mark()
callbacks.callbacks_of("native")
mark()
make_controller(prepared.config, prepared.reference, prepared.model)
mark()
result = run_prepared(prepared)
mark()
assert not result.diverged, result.error
phases = ("import", "prepare", "twin kernels", "controller", "run")
print(json.dumps({**{p: wall[i + 1] - wall[i] for i, p in enumerate(phases)},
                  "cpu_s": {p: cpu[i + 1] - cpu[i] for i, p in enumerate(phases)},
                  "compile_cpu_s": _kernel_cache.COMPILE_SECONDS}))
"""


def run_child(method: str, cache_dir: Path | None) -> dict[str, Any]:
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
    proc = subprocess.run(
        [sys.executable, "-c", CHILD, method],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
        check=False,
    )
    if proc.returncode != 0:
        raise RuntimeError(
            f"{method} start-up child failed ({proc.returncode}): {proc.stderr.strip()[-2000:]}"
        )
    return json.loads(proc.stdout.strip().splitlines()[-1])


def measure(methods: Sequence[str], warm_repeats: int, cold: bool) -> list[dict[str, Any]]:
    """Per method: the cold run (if asked) on a fresh cache, then the warm runs on that cache; medians."""
    rows = []
    for method in methods:
        with tempfile.TemporaryDirectory(prefix="pam-axis-kernels-") as tmp:
            cache = Path(tmp) if cold else None
            cases = {"cold": [run_child(method, cache)]} if cold else {}
            cases["warm"] = [run_child(method, cache) for _ in range(warm_repeats)]
        for case, runs in cases.items():
            phases = {p: float(np.median([r[p] for r in runs])) for p in PHASES}
            rows.append({
                "method": method,
                "case": case,
                "repeats": len(runs),
                "phases_s": phases,
                "total_s": float(np.median([sum(r[p] for p in PHASES) for r in runs])),
                "cpu_s": {p: float(np.median([r["cpu_s"][p] for r in runs])) for p in PHASES},
                "cpu_total_s": float(np.median([sum(r["cpu_s"].values()) for r in runs])),
                "compile_cpu_s": runs[0]["compile_cpu_s"],
            })  # fmt: skip
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark, print the table, write JSON and markdown."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="paper only, warm only, one repeat")
    parser.add_argument("--repeats", type=int, default=3, help="warm runs per method (default 3)")
    add_output_args(parser, "cold_start")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")
    methods, repeats, cold = (("paper",), 1, False) if args.quick else (METHODS, args.repeats, True)
    load = [os.getloadavg()[0]]
    rows = measure(methods, repeats, cold)
    load.append(os.getloadavg()[0])
    headers = [
        "controller",
        "kernel cache",
        *(f"{p} [s]" for p in PHASES),
        "total [s]",
        "CPU total [s]",
        "CPU twin kernels [s]",
        "CPU controller [s]",
    ]
    table = [
        [
            r["method"],
            "empty" if r["case"] == "cold" else "filled",
            *(fmt(r["phases_s"][p], ".2f") for p in PHASES),
            fmt(r["total_s"], ".2f"),
            fmt(r["cpu_total_s"], ".2f"),
            fmt(r["cpu_s"]["twin kernels"], ".2f"),
            fmt(r["cpu_s"]["controller"], ".2f"),
        ]
        for r in rows
    ]
    start, end = load
    lines = [
        f"- 1-minute load average {start:.1f} at the start, {end:.1f} at the end ({machine_info()['nproc']} "
        "CPUs): wall times stretch with the load; the CPU times (user + system, this process) much less."
    ]
    by = {(r["method"], r["case"]): r for r in rows}
    for method in methods:
        if (method, "cold") in by:
            extra = by[(method, "cold")]["total_s"] - by[(method, "warm")]["total_s"]
            extra_cpu = by[(method, "cold")]["cpu_total_s"] - by[(method, "warm")]["cpu_total_s"]
            lines.append(
                f"- {method}: the first run on an empty kernel cache takes {extra:.1f} s longer than on a "
                f"filled one, {extra_cpu:.1f} s more CPU (compiling and caching the twin's callbacks and the "
                f"controller's kernels)."
            )
            compiled = by[(method, "cold")]["compile_cpu_s"]
            top = sorted(compiled.items(), key=lambda kv: -kv[1])
            parts = ", ".join(f"{module} {seconds:.1f}" for module, seconds in top if seconds >= 0.05)
            lines.append(
                f"  CPU s compiling, by module (its kernels without those they call; "
                f"{sum(compiled.values()):.1f} in all): {parts}."
            )
    report(args, machine_info(), headers, table, "\n".join(lines), rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
