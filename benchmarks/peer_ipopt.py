"""The project's NMPC against a standard multiple-shooting NMPC solved by CasADi + IPOPT, on the same task.

Both controllers run in this process, one after the other, on the same twin (same plant parameters and sensor
seed), the same reference, the same sensors, the same velocity estimate, disturbance observer and valve
inverse: only the NMPC differs (:mod:`benchmarks.peer_controller`). The project's controller runs before AND
after the peer, so that a change of machine load during the run shows up as a difference between its two runs.

Reported side by side: position errors (max, while moving, steady state), mean-pressure errors (moving / at
rest) from :func:`pam_axis.scenarios.outputs.metrics.compute_metrics`, the NMPC time per sample (median, p99,
max) and the time of the whole controller sample, and the ratios.

Run from the repository root::

    python -m benchmarks.peer_ipopt                      # the nominal scenario, in full
    python -m benchmarks.peer_ipopt --duration-s 3.0     # a shortened task (both controllers)
    python -m benchmarks.peer_ipopt --quick              # a few hundred samples (what the tests run)
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from collections.abc import Sequence
from typing import Any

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
from benchmarks.peer_controller import PeerController
from benchmarks.peer_nmpc import PeerConfig
from pam_axis.control.controller import Controller
from pam_axis.scenarios.closed_loop.loop import LoopHooks, simulate
from pam_axis.scenarios.closed_loop.runner import Prepared, prepare
from pam_axis.scenarios.outputs.metrics import compute_metrics
from pam_axis.scenarios.schema.scenario import ScenarioError, resolve_source
from pam_axis.twin.plant import Twin

#: What the issue expects: the project's NMPC step at least this many times faster ...
EXPECTED_SPEEDUP = 50.0
#: ... at a maximum position error within this factor of the peer's.
EXPECTED_ERROR_FACTOR = 1.5
#: --quick: simulated time, s.
QUICK_DURATION_S = 0.2


class _StepTimes(LoopHooks):
    """Collects the wall time of every whole controller sample (``controller.last.step_time_s``)."""

    def __init__(self, controller: Controller) -> None:
        self.controller = controller
        self.times: list[float] = []

    def voltages(self, t: float, voltages: tuple[float, float]) -> tuple[float, float]:
        self.times.append(self.controller.last.step_time_s)
        return voltages


def run_case(prepared: Prepared, controller: Controller) -> dict[str, Any]:
    """Close the loop around a fresh twin of the scenario with ``controller``; metrics and timings."""
    scenario = prepared.scenario
    twin = Twin(prepared.plant, seed=scenario.plant.seed)
    start = prepared.reference.at(0.0)
    hooks = _StepTimes(controller)
    with twin:
        p_left, p_right = twin.equilibrium_pressures(start.z, start.p_mean)
        twin.reset(z=start.z, p_left=p_left, p_right=p_right)
        loop = simulate(twin, controller, scenario.duration_s, hooks=hooks)
    metrics = compute_metrics(loop.series)
    volts = np.column_stack([loop.series["valve_left_v"], loop.series["valve_right_v"]])
    vmax = prepared.plant.valve.max_voltage
    return {
        "metrics": metrics,
        "valve_activity": {
            "rms_voltage_change_v": float(np.sqrt(np.mean(np.diff(volts, axis=0) ** 2)))
            if len(volts) > 1
            else 0.0,
            "saturated_share": float(np.mean((volts <= 0.0) | (volts >= vmax))),
        },
        "nmpc_time": time_summary(loop.series["nmpc_time_s"]),
        "step_time": time_summary(hooks.times),
        "wall_time_s": loop.wall_time_s,
        "diverged": loop.diverged,
        "error": loop.error,
        "controller_stats": dict(loop.controller_stats),
        "samples": len(loop.series["t_s"]),
        "_raw": {"nmpc_time": np.asarray(loop.series["nmpc_time_s"]), "step_time": np.asarray(hooks.times)},
    }


def _pooled_times(a: dict[str, Any], b: dict[str, Any], key: str) -> dict[str, float]:
    """Summary of the samples of two runs pooled (the project's runs before and after the peer)."""
    return time_summary(np.concatenate([a["_raw"][key], b["_raw"][key]]))


def compare(project: dict[str, Any], project_again: dict[str, Any], peer: dict[str, Any]) -> dict[str, Any]:
    """Ratios and verdicts of the comparison."""
    mp, mq = project["metrics"], peer["metrics"]
    t_proj = _pooled_times(project, project_again, "nmpc_time")
    s_proj = _pooled_times(project, project_again, "step_time")
    speedup = peer["nmpc_time"]["median_s"] / t_proj["median_s"]
    speedup_step = peer["step_time"]["median_s"] / s_proj["median_s"]
    err_ratio = mp["max_position_error_m"] / mq["max_position_error_m"]
    steady_ratio = (
        mp["max_position_error_steady_m"] / mq["max_position_error_steady_m"]
        if mp["has_steady_samples"] and mq["has_steady_samples"]
        else float("nan")
    )
    drift = (
        abs(project["nmpc_time"]["median_s"] - project_again["nmpc_time"]["median_s"]) / t_proj["median_s"]
    )
    verdict = []
    verdict.append(
        f"NMPC step: the project's is {speedup:.0f}x faster than the IPOPT peer's (median; expectation >= "
        f"{EXPECTED_SPEEDUP:.0f}x: {'met' if speedup >= EXPECTED_SPEEDUP else 'NOT met'})."
    )
    if err_ratio <= 1.0:
        verdict.append(
            f"Tracking: the project's maximum position error is {1.0 / err_ratio:.2f}x SMALLER than the "
            "peer's."
        )
    else:
        verdict.append(
            f"Tracking: the project's maximum position error is {err_ratio:.2f}x the peer's (expectation <= "
            f"{EXPECTED_ERROR_FACTOR}x: {'met' if err_ratio <= EXPECTED_ERROR_FACTOR else 'NOT met'})."
        )
        if err_ratio > EXPECTED_ERROR_FACTOR:
            verdict.append("The IPOPT peer tracks clearly better than the project's controller on this task.")
    for label, key in (
        ("steady-state position error", "max_position_error_steady_m"),
        ("mean-pressure error while moving", "max_mean_pressure_error_moving_bar"),
        ("mean-pressure error at rest", "max_mean_pressure_error_steady_bar"),
    ):
        a, b = mp[key], mq[key]
        if np.isfinite(a) and np.isfinite(b) and b > 0.0 and a / b > EXPECTED_ERROR_FACTOR:
            verdict.append(
                f"The IPOPT peer is clearly better in the {label}: {a / b:.1f}x smaller than the project's."
            )
    if drift > 0.2:
        verdict.append(
            f"Machine load changed during the run: the project's median step differs by {100 * drift:.0f} % "
            "between its runs before and after the peer."
        )
    return {
        "nmpc_step_speedup_median": speedup,
        "controller_step_speedup_median": speedup_step,
        "max_position_error_ratio_project_over_peer": err_ratio,
        "steady_position_error_ratio_project_over_peer": steady_ratio,
        "project_timing_drift": drift,
        "project_nmpc_time": t_proj,
        "project_step_time": s_proj,
        "speedup_expectation_met": bool(speedup >= EXPECTED_SPEEDUP),
        "error_expectation_met": bool(err_ratio <= EXPECTED_ERROR_FACTOR),
        "verdict": verdict,
    }


def _rows(project: dict[str, Any], peer: dict[str, Any], cmp: dict[str, Any]) -> list[list[str]]:
    mp, mq = project["metrics"], peer["metrics"]
    tp, ts = cmp["project_nmpc_time"], cmp["project_step_time"]

    def mm(m: dict[str, Any], k: str) -> float:
        return 1e3 * m[k]

    def ratio(a: float, b: float) -> str:
        return fmt(a / b, ".2f") if b and np.isfinite(a) and np.isfinite(b) else "-"

    def speedup(a: float, b: float) -> str:
        return f"{b / a:.0f}x faster" if a > 0.0 else "-"

    rows: list[list[str]] = []
    for label, key in (
        ("max position error [mm]", "max_position_error_m"),
        ("max position error while moving [mm]", "max_position_error_moving_m"),
        ("max position error steady state [mm]", "max_position_error_steady_m"),
        ("rms position error [mm]", "rms_position_error_m"),
    ):
        rows.append([label, fmt(mm(mp, key), ".3f"), fmt(mm(mq, key), ".3f"), ratio(mp[key], mq[key])])
    for label, key in (
        ("mean-pressure error moving [bar]", "max_mean_pressure_error_moving_bar"),
        ("mean-pressure error at rest [bar]", "max_mean_pressure_error_steady_bar"),
    ):
        rows.append([label, fmt(mp[key], ".3f"), fmt(mq[key], ".3f"), ratio(mp[key], mq[key])])
    va, vb = project["valve_activity"], peer["valve_activity"]
    rows.append(
        [
            "valve command change rms [V/sample]",
            fmt(va["rms_voltage_change_v"], ".3f"),
            fmt(vb["rms_voltage_change_v"], ".3f"),
            ratio(va["rms_voltage_change_v"], vb["rms_voltage_change_v"]),
        ]
    )
    rows.append(
        [
            "valve commands saturated [%]",
            fmt(100 * va["saturated_share"], ".1f"),
            fmt(100 * vb["saturated_share"], ".1f"),
            "-",
        ]
    )
    for label, a, b in (
        ("NMPC time median [ms]", tp["median_s"], peer["nmpc_time"]["median_s"]),
        ("NMPC time p99 [ms]", tp["p99_s"], peer["nmpc_time"]["p99_s"]),
        ("NMPC time max [ms]", tp["max_s"], peer["nmpc_time"]["max_s"]),
        ("controller sample median [ms]", ts["median_s"], peer["step_time"]["median_s"]),
        ("controller sample p99 [ms]", ts["p99_s"], peer["step_time"]["p99_s"]),
    ):
        rows.append([label, fmt(1e3 * a, ".4f"), fmt(1e3 * b, ".3f"), speedup(a, b)])
    st = peer["controller_stats"]
    rows.append(
        [
            "IPOPT iterations median / max",
            "-",
            f"{st['ipopt_iterations_median']:.0f} / {st['ipopt_iterations_max']}",
            "-",
        ]
    )
    rows.append(
        [
            "IPOPT failures / iteration limit",
            "-",
            f"{st['ipopt_failures']} / {st['ipopt_iteration_limit']}",
            "-",
        ]
    )
    return rows


HEADERS = ["quantity", "project NMPC", "CasADi + IPOPT peer", "project / peer (times: speedup)"]
#: Samples each controller runs before the measurement (JIT-compiled kernels loaded, caches warm).
WARM_UP_S = 0.05


def markdown(result: dict[str, Any]) -> str:
    """Render the README snippet: task, table, verdict and machine."""
    task = result["task"]
    lines = [
        f"Measured by `python -m benchmarks.peer_ipopt` on {task['description']}.",
        "",
        markdown_table(HEADERS, result["table"]),
        "",
        *[f"- {v}" for v in result["comparison"]["verdict"]],
        "",
        f"Machine: {machine_line(result['machine'])}.",
    ]
    return "\n".join(lines)


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """Command line of the script."""
    p = argparse.ArgumentParser(prog="python -m benchmarks.peer_ipopt", description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--scenario", default="nominal", help="built-in scenario name or .toml file (default: nominal)"
    )
    p.add_argument(
        "--duration-s",
        type=float,
        default=None,
        help="shorten the task to this simulated time, s (both controllers; default: the whole scenario)",
    )
    p.add_argument(
        "--max-iter",
        type=int,
        default=PeerConfig.max_iter,
        help=f"IPOPT iteration limit per sample (default {PeerConfig.max_iter})",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help=f"tiny configuration ({QUICK_DURATION_S} s of the scenario) to check the script runs",
    )
    add_output_args(p, "peer_ipopt")
    args = p.parse_args(argv)
    if args.duration_s is not None and not args.duration_s > 0.0:
        p.error(f"--duration-s {args.duration_s}: must be > 0")
    if args.max_iter < 1:
        p.error(f"--max-iter {args.max_iter}: must be >= 1")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    """Run the comparison, print the table, write JSON and markdown; returns the exit code."""
    args = parse_args(argv)
    try:
        scenario = resolve_source(args.scenario)
        full = prepare(scenario)
        duration = QUICK_DURATION_S if args.quick else args.duration_s
        prepared = full
        if duration is not None and duration < full.scenario.duration_s:
            prepared = dataclasses.replace(full, scenario=full.scenario.with_overrides(duration_s=duration))
    except ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    sc = prepared.scenario
    shortened = sc.duration_s < full.scenario.duration_s
    cfg = prepared.config
    peer_cfg = PeerConfig(horizon=cfg.horizon, sample_time=cfg.sample_time, max_iter=args.max_iter)
    description = (
        f"scenario '{sc.name}' ({sc.duration_s:g} s simulated"
        + (f" of {full.scenario.duration_s:g} s: SHORTENED, both controllers" if shortened else ", in full")
        + f"; M = {cfg.horizon}, t_s = {1e3 * cfg.sample_time:g} ms, "
        + f"carriage {sc.plant.carriage_mass_kg:g} kg)"
    )
    print(f"Task: {description}", flush=True)

    t0 = time.perf_counter()
    warm = dataclasses.replace(prepared, scenario=sc.with_overrides(duration_s=min(WARM_UP_S, sc.duration_s)))
    run_case(warm, Controller(cfg, prepared.reference))
    run_case(warm, PeerController(cfg, prepared.reference, peer=peer_cfg))
    print("project controller ...", flush=True)
    project = run_case(prepared, Controller(cfg, prepared.reference))
    print("CasADi + IPOPT peer ...", flush=True)
    build0 = time.perf_counter()
    peer_ctrl = PeerController(cfg, prepared.reference, peer=peer_cfg)
    build_s = time.perf_counter() - build0
    peer = run_case(prepared, peer_ctrl)
    print("project controller again ...", flush=True)
    project_again = run_case(prepared, Controller(cfg, prepared.reference))
    total_s = time.perf_counter() - t0

    failed = [
        name
        for name, r in (("project", project), ("peer", peer), ("project (2nd)", project_again))
        if r["diverged"]
    ]
    cmp = compare(project, project_again, peer)
    table = _rows(project, peer, cmp)
    result = {
        "task": {
            "description": description,
            "scenario": sc.name,
            "simulated_s": sc.duration_s,
            "scenario_duration_s": full.scenario.duration_s,
            "shortened": shortened,
            "horizon": cfg.horizon,
            "sample_time_s": cfg.sample_time,
        },
        "peer_config": dataclasses.asdict(peer_cfg),
        "peer_build_time_s": build_s,
        "project": project,
        "project_second_run": project_again,
        "peer": peer,
        "comparison": cmp,
        "table": table,
        "failed_runs": failed,
        "benchmark_wall_time_s": total_s,
        "machine": machine_info(),
    }
    print()
    print(text_table(HEADERS, table))
    print()
    for v in cmp["verdict"]:
        print(v)
    print(f"\nPeer NLP built in {build_s:.2f} s; benchmark wall time {total_s:.1f} s.")
    print(f"Machine: {machine_line(result['machine'])}")
    for r in (project, project_again, peer):
        r.pop("_raw", None)
    write_json(args.json_out, result)
    write_text(args.md_out, markdown(result))
    print(f"Wrote {args.json_out} and {args.md_out}")
    if failed:
        for name, r in (("project", project), ("peer", peer), ("project (2nd)", project_again)):
            if r["diverged"]:
                print(f"error: the {name} run failed: {r['error']}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
