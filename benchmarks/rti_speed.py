"""The rti's NMPC step against the paper method's over a whole scenario, measured in one run.

Run from the repository root::

    python -m benchmarks.rti_speed            # whole nominal scenario, and 43 kg with the mass estimate
    python -m benchmarks.rti_speed --quick    # 0.6 s of each (keeps the script from rotting)

Each (method, case) runs its closed loop once, the NMPC step's wall time taken by the loop as in
``benchmarks/controllers.py`` (the "loop" columns), and the arguments of every step's NMPC part recorded
around the sample (estimated state, disturbance estimate, sample index, input sequence, previous input and
model parameters). Then the recorded
steps of the two methods are replayed through each controller's own ``nmpc_step``, sample by sample in turn,
``--repeats`` times each, and the least CPU time of each kept (``time.thread_time_ns``): on a shared machine
the wall-clock medians of two separate runs move with the other load, the replayed CPU times much less.
Printed per case: the medians over the whole run, over the strokes and over the dwells (reference moving or
not), the ratio rti / paper, the rti's interior-point iterations per sample, tracking, and the load average
before and after.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from typing import Any

import numpy as np

from benchmarks.common import add_output_args, fmt, machine_info, report

#: (label, carriage-mass override, mass estimation).
CASES = (("nominal", None, False), ("43 kg + mass est.", 43.0, True))
METHODS = ("paper", "rti")


def record(method: str, mass: float | None, mass_est: bool, duration: float | None) -> dict[str, Any]:
    """Run one closed loop; return its controller, recorded steps, loop step times and metrics."""
    from pam_axis.scenarios.closed_loop.runner import make_controller, prepare, run_with
    from pam_axis.scenarios.schema.scenario import load_builtin

    sc = load_builtin("nominal")
    if mass is not None:
        sc = sc.with_overrides(carriage_mass_kg=mass)
    if duration is not None:
        sc = sc.with_overrides(duration_s=duration)
    prep = prepare(sc, controller={"method": method, "mass_estimation": mass_est})
    ctrl = make_controller(prep.config, prep.reference, prep.model)
    steps: list[tuple] = []
    step = ctrl.step
    has_prev = hasattr(ctrl, "_u_prev")

    def recording(reading: Any) -> tuple[float, float]:
        # what the step's NMPC part starts from: read around the step, outside the loop's timing of it
        u, prev = ctrl._u.copy(), ctrl._u_prev.copy() if has_prev else None
        v = step(reading)
        last = ctrl.last
        steps.append((ctrl._x0.copy(), last.tau_u_hat, last.k, u, prev, ctrl.theta.copy()))
        return v

    ctrl.step = recording
    r = run_with(prep, ctrl)
    del ctrl.step
    s = r.series
    moving = np.r_[False, np.abs(np.diff(s["z_ref_m"])) > 1e-9]
    return {
        "ctrl": ctrl,
        "steps": steps,
        "moving": moving[: len(steps)],
        "loop_s": np.asarray(s["nmpc_time_s"]),
        "metrics": r.metrics,
    }


def replay(runs: dict[str, dict[str, Any]], repeats: int) -> dict[str, np.ndarray]:
    """Least CPU time of each recorded step over ``repeats`` calls, the methods interleaved per sample, s."""
    n = min(len(r["steps"]) for r in runs.values())
    out = {m: np.empty(n) for m in runs}
    clock = time.thread_time_ns
    for i in range(n):
        for m, run in runs.items():
            ctrl = run["ctrl"]
            x0, tau_hat, k, u, prev, theta = run["steps"][i]
            ctrl.theta[:] = theta
            best = 1 << 62
            for _ in range(repeats):
                ctrl._u[:] = u
                if prev is not None:
                    ctrl._u_prev[:] = prev
                t0 = clock()
                ctrl.nmpc_step(x0, tau_hat, k)
                best = min(best, clock() - t0)
            out[m][i] = best * 1e-9
    return out


def _us(seconds: float | None) -> str:
    return fmt(None if seconds is None else 1e6 * seconds, ".1f")


def main(argv: list[str] | None = None) -> int:
    """Run the comparison and write its table; returns the exit code."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="0.6 s of each run")
    p.add_argument("--repeats", type=int, default=10, help="calls per recorded step (least CPU time kept)")
    add_output_args(p, "rti_speed")
    args = p.parse_args(argv)
    duration = 0.6 if args.quick else None
    t_start = time.perf_counter()
    load_before = os.getloadavg()
    headers = ["case", "method", "loop median / p99 us", "replayed median us", "strokes us", "dwells us",
               "rti / paper", "IP iterations per sample", "moving / steady mm"]  # fmt: skip
    table, rows = [], []
    for case, mass, mass_est in CASES:
        runs = {m: record(m, mass, mass_est, duration) for m in METHODS}
        cpu = replay(runs, args.repeats)
        paper_median = float(np.median(cpu["paper"]))
        for m in METHODS:
            run, t = runs[m], cpu[m]
            mv = run["moving"][: t.size]
            met = run["metrics"]
            stats = met["controller_stats"]
            row = {
                "case": case,
                "method": m,
                "loop_median_s": float(np.median(run["loop_s"])),
                "loop_p99_s": float(np.percentile(run["loop_s"], 99)),
                "replay_median_s": float(np.median(t)),
                "replay_stroke_median_s": float(np.median(t[mv])) if mv.any() else None,
                "replay_dwell_median_s": float(np.median(t[~mv])) if (~mv).any() else None,
                "ratio_to_paper": float(np.median(t)) / paper_median,
                "mean_qp_iterations": stats.get("mean_qp_iterations"),
                "max_moving_m": met["max_position_error_moving_m"],
                "max_steady_m": met["max_position_error_steady_m"],
                "samples": int(t.size),
            }
            rows.append(row)
            table.append([
                case, m,
                f"{fmt(1e6 * row['loop_median_s'], '.1f')} / {fmt(1e6 * row['loop_p99_s'], '.0f')}",
                fmt(1e6 * row["replay_median_s"], ".1f"),
                _us(row["replay_stroke_median_s"]), _us(row["replay_dwell_median_s"]),
                fmt(row["ratio_to_paper"], ".2f"), fmt(row["mean_qp_iterations"], ".3f"),
                f"{fmt(1e3 * row['max_moving_m'], '.3f')} / {fmt(1e3 * row['max_steady_m'], '.3f')}",
            ])  # fmt: skip
    load_after = os.getloadavg()
    note = (
        f"1-minute load average {load_before[0]:.1f} at the start, {load_after[0]:.1f} at the end "
        f"({args.repeats} calls per recorded step, the least CPU time kept)"
    )
    results = {
        "rows": rows,
        "load_before": load_before,
        "load_after": load_after,
        "repeats": args.repeats,
        "quick": bool(args.quick),
        "wall_time_s": time.perf_counter() - t_start,
    }
    report(args, machine_info(), headers, table, note, results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
