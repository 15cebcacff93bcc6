"""Where the closed loop's wall time goes: timestamps around the parts of a sample, and a cProfile by area.

Used by :mod:`benchmarks.closed_loop`; each function runs one headless closed loop of a prepared scenario.
"""

from __future__ import annotations

import cProfile
import io
import os
import pstats
import time
from pathlib import Path
from typing import Any

import numpy as np

from pam_axis.control.controller import Controller
from pam_axis.scenarios.closed_loop.loop import LoopHooks, simulate
from pam_axis.scenarios.closed_loop.runner import Prepared, run_prepared
from pam_axis.twin.plant import Twin

#: Areas the profile's own time is summed over: (label, test on the function's file and name).
PROFILE_AREAS = (
    ("MuJoCo mj_step (native)", lambda f, n: "mujoco" in n and "mj_step" in n),
    ("twin: Python MuJoCo callbacks", lambda f, n: f"twin{os.sep}callbacks.py" in f),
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


def time_split(prepared: Prepared) -> dict[str, Any]:
    """Where the wall time of one headless closed loop goes, measured with timestamps (no profiler).

    Per sample: the twin step (voltages applied until the next sample starts), the controller step (of which
    the NMPC kernel), and the rest of the sample (sensor reading, true state and reference for the record).
    """
    scenario = prepared.scenario
    controller = Controller(prepared.config, prepared.reference)
    twin = Twin(prepared.plant, seed=scenario.plant.seed)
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
        "twin step (MuJoCo + Python callbacks, spools, friction)": twin_s,
        "controller step: NMPC kernel": nmpc_s,
        "controller step: estimator, observer, valve inverse, bookkeeping": ctrl_s - nmpc_s,
        "sensors, true state, reference for the record": sample_s - ctrl_s,
    }
    return {
        "samples": n,
        "wall_time_s": total,
        "loop_wall_time_s": loop.wall_time_s,
        "parts_s": parts,
        "shares": {k: v / total for k, v in parts.items()},
        "per_sample_us": {k: 1e6 * v / n for k, v in parts.items()},
        "per_call_us": {k: 1e6 * v for k, v in per_call.items()},
    }
