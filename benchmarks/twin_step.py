"""Cost of the digital twin, Python reference callbacks against the compiled ones, side by side.

Run from the repository root::

    python -m benchmarks.twin_step            # full
    python -m benchmarks.twin_step --quick    # tiny configuration (keeps the script from rotting)

Five cases, measured in one run, interleaved over ``--repeats`` rounds (median of the rounds):

- ``mj_step`` on the twin's model with no callbacks installed (MuJoCo alone: user actuators give zero force);
- ``mj_step`` with the Python callbacks and with the native (numba ``cfunc``) callbacks: muscle force gain
  and bias, spool and pressure dynamics, friction;
- ``Twin.step`` (one 2 ms control period: one ``mj_step(nstep=substeps)`` call, the state refresh and the
  checks) with either implementation.

The twin is driven open loop by a slow symmetric voltage wave around the closed voltage, so the carriage moves
and the valves work while the plant stays inside its end stops.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

import mujoco
import numpy as np

from benchmarks.common import (
    add_output_args,
    fmt,
    machine_info,
    report,
)
from pam_axis.twin.actuators.callbacks import PHYSICS
from pam_axis.twin.model.builder import build_model
from pam_axis.twin.params import PlantParameters
from pam_axis.twin.plant import Twin


def _voltages(k: int) -> tuple[float, float]:
    """Give a slow antagonistic wave: +-0.6 V around 5 V at 0.5 Hz (2 ms periods)."""
    dv = 0.6 * math.sin(2.0 * math.pi * 0.5 * k * 2e-3)
    return 5.0 + dv, 5.0 - dv


def time_bare_step(model: mujoco.MjModel, steps: int) -> float:
    """Seconds per ``mj_step`` of the model with no callbacks installed (call outside the twin's context)."""
    data = mujoco.MjData(model)
    start = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(model, data)
    return (time.perf_counter() - start) / steps


def time_callback_step(twin: Twin, steps: int) -> float:
    """Seconds per ``mj_step`` of the twin's model with the installed callbacks (valves held)."""
    model, data = twin.model, twin.data
    start = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(model, data)
    return (time.perf_counter() - start) / steps


def time_period(twin: Twin, periods: int) -> float:
    """Seconds per ``Twin.step`` (one 2 ms control period)."""
    start = time.perf_counter()
    for k in range(periods):
        twin.step(_voltages(k))
    return (time.perf_counter() - start) / periods


def measure(repeats: int, steps: int, periods: int) -> dict:
    """Interleaved medians of the five cases."""
    params = PlantParameters()
    bare = []
    callback: dict[str, list[float]] = {name: [] for name in PHYSICS}
    period: dict[str, list[float]] = {name: [] for name in PHYSICS}
    bare_model = build_model(params)
    twins = {name: Twin(params, seed=0, physics=name) for name in PHYSICS}
    p_l, p_r = twins["native"].equilibrium_pressures(0.0, 4e5)
    for twin in twins.values():
        with twin:  # warm-up: first calls, caches, compiled callbacks
            twin.reset(0.0, p_l, p_r)
            time_period(twin, 20)
    for _ in range(repeats):
        bare.append(time_bare_step(bare_model, steps))
        for name, twin in twins.items():
            with twin:
                twin.reset(0.0, p_l, p_r)
                callback[name].append(time_callback_step(twin, steps))
                twin.reset(0.0, p_l, p_r)
                period[name].append(time_period(twin, periods))
    substeps = twins["native"].substeps
    out = {
        "plant_timestep_s": params.simulation.timestep,
        "substeps_per_period": substeps,
        "mj_step_bare_median_s": float(np.median(bare)),
        "repeats": repeats,
        "load_average_1min": os.getloadavg()[0],
    }
    for name in PHYSICS:
        per_period = float(np.median(period[name]))
        out[f"mj_step_{name}_median_s"] = float(np.median(callback[name]))
        out[f"period_{name}_median_s"] = per_period
        out[f"twin_real_time_factor_{name}"] = params.simulation.control_period / per_period
    out["period_speedup_native_over_python"] = out["period_python_median_s"] / out["period_native_median_s"]
    return out


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark, print the table, write JSON and markdown."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny configuration")
    parser.add_argument("--repeats", type=int, default=7, help="interleaved rounds (default 7)")
    add_output_args(parser, "twin_step")
    args = parser.parse_args(argv)
    repeats, steps, periods = (2, 200, 50) if args.quick else (args.repeats, 4000, 1000)
    if repeats < 1:
        parser.error("--repeats must be >= 1")
    res = measure(repeats, steps, periods)
    info = machine_info()
    headers = ["case", "python callbacks [us]", "native callbacks [us]"]
    rows = [
        ["mj_step, no callbacks (MuJoCo alone)", fmt(res["mj_step_bare_median_s"] * 1e6, ".1f"), "-"],
        [
            "mj_step, twin callbacks",
            fmt(res["mj_step_python_median_s"] * 1e6, ".1f"),
            fmt(res["mj_step_native_median_s"] * 1e6, ".1f"),
        ],
        [
            f"Twin.step (2 ms = {res['substeps_per_period']} plant steps)",
            fmt(res["period_python_median_s"] * 1e6, ".1f"),
            fmt(res["period_native_median_s"] * 1e6, ".1f"),
        ],
    ]
    dt_ms = res["plant_timestep_s"] * 1e3
    notes = (
        f"plant dt {dt_ms:g} ms; one 2 ms period with the native callbacks takes "
        f"{res['period_native_median_s'] * 1e6:.1f} us (target <= 20 us), "
        f"{res['period_speedup_native_over_python']:.1f}x faster than with the Python ones; the twin alone "
        "runs "
        f"{res['twin_real_time_factor_native']:.0f}x faster than real time. "
        f"1-min load average during the run: {res['load_average_1min']:.1f} on {info['nproc']} CPUs."
    )
    report(args, info, headers, rows, notes, res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
