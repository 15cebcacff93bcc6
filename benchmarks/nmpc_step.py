"""NMPC step timing: the compiled step at M = 25 .. 150, its parts, and the finite-difference variant.

Run from the repository root::

    python -m benchmarks.nmpc_step            # full: M = 25, 50, 75, 100, 150, one stroke each way
    python -m benchmarks.nmpc_step --quick    # tiny configuration (keeps the script from rotting)

For every horizon the controller runs closed loop on the twin (nominal plant and trajectory) and records the
wall time of each NMPC step (end point by the flatness inverse, projected prediction, horizon Jacobian,
Cholesky of S, Armijo line search, shift), as :attr:`pam_axis.control.controller.StepInfo.nmpc_time_s`
measures it. The same run is repeated with the paper's numerical variant (A_i, B_i by finite differences); the
ratio of the medians is measured in the same process. The share of the parts is measured at M = 75 by
re-running each compiled part on states recorded along the run (``repeats`` calls per state, median per
part): the projected prediction that also gives each stage's exact A_i, B_i, the chain rule of eq. (23), the
factorisation (S = J J^T, Cholesky, solve) and the line search (its candidate predictions), each timed as a
separate call from Python, beside the median of the whole step in the loop (which also holds the end point by
the flatness inverse and the shift). The whole controller sample (velocity estimate, observer, NMPC, valve
inverse, Python glue) is reported beside it.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from benchmarks.common import (
    add_output_args,
    fmt,
    machine_info,
    machine_line,
    markdown_table,
    text_table,
    time_summary,
    write_json,
    write_text,
)
from pam_axis.control.controller import Controller, ControllerConfig
from pam_axis.control.flatness import flat_point
from pam_axis.control.nmpc import (
    JAC_EXACT,
    STAGE_JAC_SIZE,
    NmpcOptions,
    chain_jacobian,
    end_cost,
    line_search,
    min_norm_step,
    predict_jac,
)
from pam_axis.control.trajectory import Reference
from pam_axis.twin.params import PlantParameters
from pam_axis.twin.plant import Twin

HORIZONS = (25, 50, 75, 100, 150)


def nominal_reference(strokes: int) -> Reference:
    """Plan the paper's trajectory: -0.33 <-> +0.33 m, 0.8 m/s, 3 m/s^2, 30 m/s^3, 4 bar, 1.5 s dwell."""
    waypoints = [0.33 if i % 2 == 0 else -0.33 for i in range(strokes)]
    return Reference.plan(
        start_m=-0.33,
        waypoints_m=waypoints,
        dwell_s=1.5,
        max_velocity=0.8,
        max_acceleration=3.0,
        max_jerk=30.0,
        mean_pressure=4.0e5,
    )


def run_loop(horizon: int, jacobian: str, ref: Reference, duration: float, record_every: int = 0):
    """Run the closed loop: (NMPC step times, whole-sample times, stats, snapshots, controller)."""
    cfg = ControllerConfig(horizon=horizon, jacobian=jacobian)
    ctrl = Controller(cfg, ref)
    twin = Twin(PlantParameters(), seed=0)
    n = round(duration / cfg.sample_time)
    times = np.empty(n)
    step_times = np.empty(n)
    snaps = []
    with twin:
        p_l, p_r = twin.equilibrium_pressures(-0.33, 4.0e5)
        twin.reset(z=-0.33, p_left=p_l, p_right=p_r)
        for k in range(n):
            reading = twin.sensors()
            if k == 0:
                ctrl.reset(reading)
            u_before = ctrl.input_sequence if record_every and k % record_every == 0 else None
            v = ctrl.step(reading)
            last = ctrl.last
            times[k] = last.nmpc_time_s
            step_times[k] = last.step_time_s
            if u_before is not None:
                x0 = np.array([last.phi, last.phi_dot, reading.p_left, reading.p_right])
                snaps.append((x0, last.tau_u_hat, u_before, last.k))
            twin.step(v)
    return times, step_times, ctrl.stats, snaps, ctrl


def time_parts(ctrl: Controller, snaps: list, repeats: int) -> dict[str, float]:
    """Median time per call of each compiled part of the step over the recorded states, s."""
    cfg = ctrl.config
    th, ts, m = ctrl.model.theta, cfg.sample_time, cfg.horizon
    w = 1.0 / np.asarray(cfg.error_scales)
    us = np.full(2, cfg.input_scale)
    grid = ctrl.grid
    x = np.empty((m + 1, 4))
    xc = np.empty((m + 1, 4))
    v = np.empty((m, 2))
    cand = np.empty((m, 2))
    lo = np.empty((m, 2))
    hi = np.empty((m, 2))
    jac = np.empty((4, 2 * m))
    ab = np.empty((m, STAGE_JAC_SIZE))
    du = np.empty(2 * m)
    e = np.empty(4)
    opts = tuple(
        NmpcOptions(
            ts, w, us, cfg.iterations, cfg.max_halvings, cfg.armijo_sigma, cfg.cond_max, True, JAC_EXACT
        )
    )
    parts: dict[str, list[float]] = {
        "prediction with stage Jacobians": [],
        "chain rule (eq. 23)": [],
        "factorisation": [],
        "line_search": [],
    }
    for x0, tau, u, k in snaps:
        j = min(k + m, grid.shape[0] - 1)
        xd = np.array(flat_point(th, *grid[j], tau)[:4])
        t0 = time.perf_counter()
        for _ in range(repeats):
            predict_jac(th, ts, x0, tau, u, x, v, lo, hi, True, ab)
        t1 = time.perf_counter()
        u_proj = v.copy()
        cost = end_cost(x, xd, w, e)
        for _ in range(repeats):
            chain_jacobian(ab, ts, w, us, jac)
        t2 = time.perf_counter()
        for _ in range(repeats):
            min_norm_step(jac, e, du, cfg.cond_max)
        t3 = time.perf_counter()
        for _ in range(repeats):
            line_search(th, opts, x0, tau, u_proj, du, xd, cost, (cand, v, xc, lo, hi, e.copy()))
        t4 = time.perf_counter()
        parts["prediction with stage Jacobians"].append((t1 - t0) / repeats)
        parts["chain rule (eq. 23)"].append((t2 - t1) / repeats)
        parts["factorisation"].append((t3 - t2) / repeats)
        parts["line_search"].append((t4 - t3) / repeats)
    return {name: float(np.median(vals)) for name, vals in parts.items()}


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark from the command line; return the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="tiny configuration: M = 25, 75 over 0.4 s")
    parser.add_argument(
        "--repeats", type=int, default=20, help="calls per recorded state for the part timings"
    )
    add_output_args(parser, "nmpc_step")
    args = parser.parse_args(argv)
    horizons = (25, 75) if args.quick else HORIZONS
    ref = nominal_reference(1 if args.quick else 2)
    duration = 0.4 if args.quick else ref.duration
    info = machine_info()
    rows, results = [], []
    parts: dict[str, float] = {}
    step_median_m75 = float("nan")
    for m in horizons:
        exact, whole, stats, snaps, ctrl = run_loop(
            m, "exact", ref, duration, record_every=25 if m == 75 else 0
        )
        fd, _, _, _, _ = run_loop(m, "fd", ref, duration)
        te, tf, tw = time_summary(exact), time_summary(fd), time_summary(whole)
        ratio = tf["median_s"] / te["median_s"]
        if m == 75:
            parts = time_parts(ctrl, snaps, max(1, args.repeats))
            step_median_m75 = te["median_s"]
        results.append(
            {
                "horizon": m,
                "exact": te,
                "finite_difference": tf,
                "fd_over_exact_median": ratio,
                "whole_controller_step": tw,
                "cholesky_fallbacks": stats["cholesky_fallbacks"],
                "line_search_failures": stats["line_search_failures"],
                "mean_halvings": stats["mean_halvings"],
            }
        )
        rows.append(
            [
                str(m),
                fmt(te["median_s"] * 1e3, ".4f"),
                fmt(te["p99_s"] * 1e3, ".4f"),
                fmt(te["max_s"] * 1e3, ".3f"),
                fmt(tf["median_s"] * 1e3, ".4f"),
                fmt(ratio, ".2f"),
                fmt(tw["median_s"] * 1e3, ".4f"),
                str(stats["cholesky_fallbacks"]),
                fmt(stats["mean_halvings"], ".2f"),
            ]
        )
    headers = [
        "M",
        "median ms",
        "p99 ms",
        "max ms",
        "FD median ms",
        "FD / exact",
        "whole step median ms",
        "Cholesky fallbacks",
        "mean halvings",
    ]
    total = sum(parts.values())
    share_rows = [[name, fmt(t * 1e6, ".2f"), fmt(100.0 * t / total, ".0f")] for name, t in parts.items()]
    share_rows.append(["whole NMPC step (median, in the loop)", fmt(step_median_m75 * 1e6, ".2f"), "-"])
    print(f"NMPC step on the twin, nominal trajectory, {duration:.2f} s per run ({machine_line(info)})")
    print(text_table(headers, rows))
    print("\nParts at M = 75 (median per separate call over recorded states, Python call overhead included):")
    print(text_table(["part", "us", "% of parts"], share_rows))
    payload = {
        "machine": info,
        "duration_s": duration,
        "results": results,
        "parts_m75_s": parts,
        "step_median_m75_s": step_median_m75,
        "targets_m75": {"median_s": 1.0e-4, "p99_s": 5.0e-4},
    }
    write_json(args.json_out, payload)
    md = (
        f"Measured on {machine_line(info)}.\n\n"
        + markdown_table(headers, rows)
        + "\n\n"
        + markdown_table(["part (M = 75)", "us", "%"], share_rows)
    )
    write_text(args.md_out, md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
