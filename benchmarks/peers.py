"""The peer table: the paper method and rti against CasADi + HPIPM (RTI), FATROP and IPOPT on the rti's OCP.

All controllers run in this process, one after the other, on the same twin, reference, sensors, velocity
estimate, disturbance observer, online mass estimate and valve inverse; only the NMPC differs. The three
peers (:class:`benchmarks.peer_controller.StagePeerController`) solve the rti's stage-cost OCP (same model,
horizon, weights, input bounds at the predicted pressures, warm start and shift): CasADi's QP interface to
HPIPM with one Gauss-Newton QP per sample (a real-time iteration, as acados runs SQP-RTI), FATROP and IPOPT
to convergence every sample. Cases: the nominal scenario, and the carriage at 43 kg with the online mass
estimate on.

Per controller and case: the maximum position error while moving and at rest, the NMPC time of a sample
(median / p99; the whole call from the estimated state to the first input, as
:attr:`pam_axis.control.controller.StepInfo.nmpc_time_s` measures it) and, for the peers, the solver call
alone. The ratios asked of the rti (its median over the paper method's, over the HPIPM peer's solver time)
come from the same run. The machine is shared: the 1-minute load average is printed before and after.

Run from the repository root::

    python -m benchmarks.peers                   # both cases in full (several minutes: the NLP peers)
    python -m benchmarks.peers --duration-s 3.0  # every run shortened to 3 s simulated
    python -m benchmarks.peers --quick           # 100 samples of the nominal case (what the tests run)
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from collections.abc import Sequence
from typing import Any

from benchmarks.common import (
    add_output_args,
    fmt,
    machine_info,
    machine_line,
    markdown_table,
    text_table,
    write_json,
    write_text,
)
from benchmarks.peer_controller import STAGE_SOLVERS, StagePeerController
from benchmarks.peer_ipopt import run_case
from pam_axis.control.methods import make_controller
from pam_axis.scenarios.closed_loop.runner import prepare
from pam_axis.scenarios.schema.scenario import load_builtin

#: (label, carriage-mass override, mass estimate on).
CASES = (("nominal", None, False), ("43 kg, mass estimate", 43.0, True))
#: (label, method or peer solver).
CONTROLLERS = (
    ("paper method", "paper"),
    ("rti", "rti"),
    (STAGE_SOLVERS["hpipm"], "hpipm"),
    (STAGE_SOLVERS["fatrop"], "fatrop"),
    (STAGE_SOLVERS["ipopt"], "ipopt"),
)
QUICK_DURATION_S = 0.2
WARM_UP_S = 0.05
HEADERS = [
    "controller",
    "case",
    "moving / steady mm",
    "NMPC call median / p99 us",
    "solver alone median / p99 us",
    "iterations median / max (rti: mean)",
    "failures / limit",
]


def _controller(kind: str, config, reference):
    if kind in ("paper", "rti"):
        return make_controller(dataclasses.replace(config, method=kind), reference)
    return StagePeerController(dataclasses.replace(config, method="rti"), reference, kind)


def _load() -> float:
    return os.getloadavg()[0]


def run(duration: float | None, kinds: Sequence[str], cases=CASES) -> list[dict[str, Any]]:
    """Every controller on every case; one row each (numbers SI)."""
    out = []
    for case, mass, estimate in cases:
        sc = load_builtin("nominal")
        if mass is not None:
            sc = sc.with_overrides(carriage_mass_kg=mass)
        if duration is not None:
            sc = sc.with_overrides(duration_s=duration)
        prepared = prepare(sc, controller={"mass_estimation": estimate})
        warm = dataclasses.replace(prepared, scenario=sc.with_overrides(duration_s=WARM_UP_S))
        for label, kind in CONTROLLERS:
            if kind not in kinds:
                continue
            ctrl = _controller(kind, prepared.config, prepared.reference)
            run_case(warm, ctrl)  # kernels loaded, caches warm; the run resets the controller
            load0 = _load()
            res = run_case(prepared, ctrl)
            stats = res["controller_stats"]
            m = res["metrics"]
            row = {
                "controller": label,
                "kind": kind,
                "case": case,
                "diverged": res["diverged"],
                "max_moving_m": m["max_position_error_moving_m"],
                "max_steady_m": m["max_position_error_steady_m"],
                "nmpc_time": res["nmpc_time"],
                "step_time": res["step_time"],
                "solver_time": stats.get("solver_time"),
                "iterations_median": stats.get("solver_iterations_median", stats.get("mean_qp_iterations")),
                "iterations_max": stats.get("solver_iterations_max"),
                "failures": stats.get("solver_failures"),
                "iteration_limit": stats.get("solver_iteration_limit", stats.get("qp_iteration_limit_hits")),
                "load_1min_before": load0,
                "load_1min_after": _load(),
                "samples": res["samples"],
            }
            print(f"{label} / {case}: median {1e6 * row['nmpc_time']['median_s']:.0f} us", flush=True)
            out.append(row)
    return out


def ratios(rows: list[dict[str, Any]]) -> dict[str, dict[str, float]]:
    """Per case: rti median / paper median, rti median / HPIPM peer's solver-alone median."""
    out: dict[str, dict[str, float]] = {}
    for case, _, _ in CASES:
        by = {r["kind"]: r for r in rows if r["case"] == case}
        if "rti" not in by:
            continue
        rti = by["rti"]["nmpc_time"]["median_s"]
        entry = {}
        if "paper" in by:
            entry["rti_over_paper_median"] = rti / by["paper"]["nmpc_time"]["median_s"]
        if "hpipm" in by and by["hpipm"]["solver_time"]:
            entry["rti_over_hpipm_solver_median"] = rti / by["hpipm"]["solver_time"]["median_s"]
        out[case] = entry
    return out


def table(rows: list[dict[str, Any]]) -> list[list[str]]:
    """Render the rows of the printed and markdown table."""

    def us(t: dict[str, float] | None) -> str:
        return "-" if t is None else f"{1e6 * t['median_s']:.0f} / {1e6 * t['p99_s']:.0f}"

    out = []
    for r in rows:
        its = "-" if r["iterations_median"] is None else fmt(r["iterations_median"], ".1f")
        if r["kind"] == "rti" and r["iterations_median"] is not None:
            its = f"mean {r['iterations_median']:.2f}"  # the rti reports the mean of its IP iterations
        if r["iterations_max"] is not None:
            its += f" / {r['iterations_max']}"
        fails = "-" if r["failures"] is None else f"{r['failures']} / {r['iteration_limit']}"
        out.append(
            [
                r["controller"],
                r["case"] + (" (diverged)" if r["diverged"] else ""),
                f"{1e3 * r['max_moving_m']:.3f} / {1e3 * r['max_steady_m']:.3f}",
                us(r["nmpc_time"]),
                us(r["solver_time"]) if r["kind"] not in ("paper", "rti") else "(the whole call)",
                its,
                fails,
            ]
        )
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Run the table, print it, write JSON and markdown; returns the exit code."""
    p = argparse.ArgumentParser(prog="python -m benchmarks.peers", description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--duration-s", type=float, default=None, help="shorten every run to this simulated time, s"
    )
    p.add_argument("--quick", action="store_true", help=f"{QUICK_DURATION_S} s of the nominal case only")
    p.add_argument(
        "--only", nargs="+", default=[k for _, k in CONTROLLERS], choices=[k for _, k in CONTROLLERS],
        help="run only these controllers",
    )  # fmt: skip
    add_output_args(p, "peers")
    args = p.parse_args(argv)
    duration = QUICK_DURATION_S if args.quick else args.duration_s
    info = machine_info()
    t0 = time.perf_counter()
    rows = run(duration, args.only, CASES[:1] if args.quick else CASES)
    rat = ratios(rows)
    tab = table(rows)
    loads = [r["load_1min_before"] for r in rows] + [r["load_1min_after"] for r in rows]
    load_line = f"1-minute load average during the runs: {min(loads):.2f} .. {max(loads):.2f} (2 CPUs)"
    ratio_lines = []
    for case, e in rat.items():
        parts = []
        if "rti_over_paper_median" in e:
            parts.append(f"rti median / paper median = {e['rti_over_paper_median']:.2f}")
        if "rti_over_hpipm_solver_median" in e:
            parts.append(f"rti median / HPIPM peer solver median = {e['rti_over_hpipm_solver_median']:.3f}")
        ratio_lines.append(f"{case}: " + "; ".join(parts))
    print(text_table(HEADERS, tab))
    for line in ratio_lines:
        print(line)
    print(load_line)
    print(machine_line(info))
    simulated = "full nominal scenario" if duration is None else f"{duration:g} s simulated per run"
    payload = {
        "machine": info,
        "duration_s": duration,
        "rows": rows,
        "ratios": rat,
        "load_line": load_line,
        "wall_time_s": time.perf_counter() - t0,
    }
    write_json(args.json_out, payload)
    md = (
        f"Measured by `python -m benchmarks.peers` ({simulated}) on {machine_line(info)}.\n\n"
        + markdown_table(HEADERS, tab)
        + "\n\n"
        + "\n".join(f"- {line}" for line in ratio_lines)
        + f"\n- {load_line}\n"
    )
    write_text(args.md_out, md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
