"""Where the closed loop's wall time goes: timestamps around the parts of a sample, and a cProfile by area.

Used by :mod:`benchmarks.closed_loop`; each function runs one headless closed loop of a prepared scenario.
Run on its own, it measures the per-sample split with the Python and with the native twin callbacks, side by
side (interleaved repeats, medians)::

    python -m benchmarks.loop_profile            # nominal scenario, 3 repeats per case
    python -m benchmarks.loop_profile --quick    # 0.5 s of it, once
"""

from __future__ import annotations

import argparse
import cProfile
import dataclasses
import io
import os
import pstats
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pam_axis.control.controller import Controller
from pam_axis.scenarios.closed_loop.loop import LoopHooks, simulate
from pam_axis.scenarios.closed_loop.runner import Prepared, prepare, run_prepared
from pam_axis.scenarios.schema.scenario import resolve_source
from pam_axis.twin.actuators.callbacks import DEFAULT_PHYSICS, PHYSICS
from pam_axis.twin.plant import Twin

#: Areas the profile's own time is summed over: (label, test on the function's file and name).
PROFILE_AREAS = (
    ("MuJoCo mj_step (native)", lambda f, n: "mujoco" in n and "mj_step" in n),
    ("twin: Python MuJoCo callbacks", lambda f, n: f"model{os.sep}callbacks.py" in f),
    (
        "twin: muscle / valve / friction / spool formulas",
        lambda f, n: any(
            f"twin{os.sep}{m}.py" in f for m in ("muscle", "valve", "friction", "spool", "kinematics")
        ),
    ),
    ("twin: plant step, sensors, state", lambda f, n: f"{os.sep}twin{os.sep}" in f),
    ("control: compiled NMPC + observer + valve inverse", lambda f, n: f"{os.sep}control{os.sep}" in f),
    ("scenarios: loop, reference sampling, metrics", lambda f, n: f"{os.sep}scenarios{os.sep}" in f),
)


def _area(filename: str, func: str) -> str:
    for label, test in PROFILE_AREAS:
        if test(filename, func):
            return label
    return "other (Python runtime, numpy, numba dispatch)"


def profile_run(prepared: Prepared, top: int = 20) -> dict[str, Any]:
    """Profile one headless run: own time per area of the code and the functions with the most own time.

    cProfile slows every Python call down, so the shares, not the absolute times, are what it tells. The own
    time of builtins (numpy methods, ``max``, numba's dispatch of a compiled kernel) is counted in the area of
    the code that called them.
    """
    prof = cProfile.Profile()
    prof.enable()
    result = run_prepared(prepared)
    prof.disable()
    stats = pstats.Stats(prof)
    total = stats.total_tt
    rows = []
    areas: dict[str, float] = {}
    for (filename, line, func), (_cc, ncalls, tottime, cumtime, callers) in stats.stats.items():  # type: ignore
        area = _area(filename, func)
        if filename == "~" and area.startswith("other") and callers:
            # A builtin (numpy method, max, numba dispatch): its own time goes to the area of its callers.
            for (c_file, _c_line, c_func), c_stat in callers.items():
                c_area = _area(c_file, c_func)
                areas[c_area] = areas.get(c_area, 0.0) + c_stat[2]
        else:
            areas[area] = areas.get(area, 0.0) + tottime
        rows.append(
            {
                "function": f"{Path(filename).name}:{line}({func})",
                "area": area,
                "calls": ncalls,
                "own_s": tottime,
                "cumulative_s": cumtime,
                "own_share": tottime / total if total else 0.0,
            }
        )
    rows.sort(key=lambda r: r["own_s"], reverse=True)
    by_area = sorted(
        ({"area": k, "own_s": v, "own_share": v / total if total else 0.0} for k, v in areas.items()),
        key=lambda r: r["own_s"],
        reverse=True,
    )
    text = io.StringIO()
    pstats.Stats(prof, stream=text).sort_stats("cumulative").print_stats(25)
    return {
        "total_s": total,
        "samples": len(result.series["t_s"]),
        "by_area": by_area,
        "top_own_time": rows[:top],
        "cumulative_report": text.getvalue(),
    }


class _SplitTimer(LoopHooks):
    """Timestamps around the parts of each sample of :func:`pam_axis.scenarios.closed_loop.loop.simulate`.

    ``before_step`` marks the start of sample k (and the end of the twin step of sample k - 1);
    ``voltages`` is called right after the controller step; the controller reports its step and NMPC times.
    """

    def __init__(self, controller: Controller) -> None:
        self.controller = controller
        self.starts: list[float] = []
        self.after_controller: list[float] = []
        self.controller_s: list[float] = []
        self.nmpc_s: list[float] = []

    def before_step(self, t: float, twin: Twin) -> None:
        self.starts.append(time.perf_counter())

    def voltages(self, t: float, voltages: tuple[float, float]) -> tuple[float, float]:
        self.after_controller.append(time.perf_counter())
        self.controller_s.append(self.controller.last.step_time_s)
        self.nmpc_s.append(self.controller.last.nmpc_time_s)
        return voltages


def time_split(prepared: Prepared, physics: str = DEFAULT_PHYSICS) -> dict[str, Any]:
    """Where the wall time of one headless closed loop goes, measured with timestamps (no profiler).

    Per sample: the twin step (voltages applied until the next sample starts), the controller step (of which
    the NMPC kernel), and the rest of the sample (sensor reading, true state and reference for the record).
    """
    scenario = prepared.scenario
    controller = Controller(prepared.config, prepared.reference)
    twin = Twin(prepared.plant, seed=scenario.plant.seed, physics=physics)
    start = prepared.reference.at(0.0)
    timer = _SplitTimer(controller)
    with twin:
        p_left, p_right = twin.equilibrium_pressures(start.z, start.p_mean)
        twin.reset(z=start.z, p_left=p_left, p_right=p_right)
        loop = simulate(twin, controller, scenario.duration_s, hooks=timer)
        # The per-sample calls the loop makes besides the controller, each timed alone (median of 200 calls).
        t_mid = 0.5 * float(prepared.reference.duration)
        calls = {
            "twin.sensors()": twin.sensors,
            "twin.state()": twin.state,
            "twin.observables()": twin.observables,
            "reference.at(t)": lambda: prepared.reference.at(t_mid),
        }
        per_call = {}
        for name, fn in calls.items():
            samples = []
            for _ in range(200):
                c0 = time.perf_counter()
                fn()
                samples.append(time.perf_counter() - c0)
            per_call[name] = float(np.median(samples))
    starts, after = np.array(timer.starts), np.array(timer.after_controller)
    n = min(len(starts) - 1, len(after) - 1)
    twin_s = float(np.sum(starts[1 : n + 1] - after[:n]))
    sample_s = float(np.sum(after[:n] - starts[:n]))
    ctrl_s = float(np.sum(timer.controller_s[:n]))
    nmpc_s = float(np.sum(timer.nmpc_s[:n]))
    total = float(starts[n] - starts[0])
    parts = {
        "twin step (MuJoCo + callbacks: muscles, valves, spools, friction)": twin_s,
        "controller step: NMPC kernel": nmpc_s,
        "controller step: estimator, observer, valve inverse, bookkeeping": ctrl_s - nmpc_s,
        "sensors, recording the series": sample_s - ctrl_s,
    }
    return {
        "physics": physics,
        "samples": n,
        "wall_time_s": total,
        "loop_wall_time_s": loop.wall_time_s,
        "parts_s": parts,
        "shares": {k: v / total for k, v in parts.items()},
        "per_sample_us": {k: 1e6 * v / n for k, v in parts.items()},
        "per_call_us": {k: 1e6 * v for k, v in per_call.items()},
    }


def measure(prepared: Prepared, repeats: int) -> dict[str, Any]:
    """Per-sample split of ``repeats`` interleaved runs per physics; per part the median over the runs."""
    runs: dict[str, list[dict[str, Any]]] = {name: [] for name in PHYSICS}
    for name in PHYSICS:  # warm-up (compiled kernels, callbacks)
        time_split(dataclasses.replace(prepared), physics=name)
    for _ in range(repeats):
        for name in PHYSICS:
            runs[name].append(time_split(prepared, physics=name))
    out: dict[str, Any] = {"repeats": repeats, "load_average_1min": os.getloadavg()[0]}
    for name, results in runs.items():
        parts = results[0]["per_sample_us"].keys()
        out[name] = {
            "per_sample_us": {k: float(np.median([r["per_sample_us"][k] for r in results])) for k in parts},
            "per_call_us": {
                k: float(np.median([r["per_call_us"][k] for r in results])) for k in results[0]["per_call_us"]
            },
            "sample_us": float(np.median([1e6 * r["wall_time_s"] / r["samples"] for r in results])),
        }
        out[name]["real_time_factor"] = prepared.plant.simulation.control_period / (
            out[name]["sample_us"] * 1e-6
        )
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Measure, print the table, write JSON and markdown."""
    from benchmarks.common import (
        add_output_args,
        fmt,
        machine_info,
        report,
    )

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="0.5 s of the scenario, once")
    parser.add_argument("--scenario", default="nominal", help="built-in name or TOML file (default nominal)")
    parser.add_argument("--repeats", type=int, default=3, help="interleaved runs per case (default 3)")
    add_output_args(parser, "loop_profile")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")
    scenario = resolve_source(args.scenario)
    if args.quick:
        scenario = dataclasses.replace(scenario, duration_s=0.5)
    prepared = prepare(scenario)
    res = measure(prepared, 1 if args.quick else args.repeats)
    info = machine_info()
    headers = ["per 2 ms sample [us]", "python callbacks", "native callbacks"]
    parts = list(res["native"]["per_sample_us"])
    rows = [
        [k, fmt(res["python"]["per_sample_us"][k], ".1f"), fmt(res["native"]["per_sample_us"][k], ".1f")]
        for k in parts
    ]
    rows.append(
        ["whole sample", fmt(res["python"]["sample_us"], ".1f"), fmt(res["native"]["sample_us"], ".1f")]
    )
    rows.append(
        [
            "real-time factor",
            fmt(res["python"]["real_time_factor"], ".1f"),
            fmt(res["native"]["real_time_factor"], ".1f"),
        ]
    )
    for k in res["native"]["per_call_us"]:
        rows.append(
            [
                f"one {k} call",
                fmt(res["python"]["per_call_us"][k], ".2f"),
                fmt(res["native"]["per_call_us"][k], ".2f"),
            ]
        )
    note = (
        f"Scenario '{scenario.name}', {res['repeats']} interleaved run(s) per case, medians; 1-min load "
        "average "
        f"{res['load_average_1min']:.1f} on {info['nproc']} CPUs."
    )
    report(args, info, headers, rows, note, res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
