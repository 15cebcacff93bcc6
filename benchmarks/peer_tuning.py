"""How the IPOPT peer's weights were chosen: the peer with several weight sets on one nominal stroke.

The default of :class:`benchmarks.peer_nmpc.PeerConfig` is the best-tracking set whose valve commands are as
calm as the project's controller's (rms change of the valve voltage per sample). This script regenerates the
evidence: every weight set below on the same shortened task, the project's controller beside them.

Run from the repository root::

    python -m benchmarks.peer_tuning             # one stroke and part of its dwell (2.2 s simulated)
    python -m benchmarks.peer_tuning --quick     # a few samples per set (what the tests run)
"""

from __future__ import annotations

import argparse
import dataclasses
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
from benchmarks.peer_controller import PeerController
from benchmarks.peer_ipopt import run_case
from benchmarks.peer_nmpc import PeerConfig
from pam_axis.control.controller import Controller
from pam_axis.scenarios.closed_loop.runner import prepare
from pam_axis.scenarios.schema.scenario import ScenarioError, resolve_source

#: Simulated time of the tuning task, s: the first stroke (about 1.2 s) and part of its dwell.
TASK_S = 2.2
QUICK_S = 0.1
_P = 1.0 / 2.0e3  # pressure weight, 1 / 20 mbar

#: (label, state weights (phi, phi_dot, p_l, p_r), input weight r, rate weight r_d).
WEIGHT_SETS: tuple[tuple[str, tuple[float, float, float, float], float, float], ...] = (
    ("phi 1/0.1 mrad", (1.0e4, 1.0e2, _P, _P), 1.0e-2, 0.0),
    ("phi 1/20 urad, rate 3x", (5.0e4, 3.0e2, _P, _P), 1.0e-2, 0.0),
    ("phi 1/20 urad, rate 3x, r_d 10", (5.0e4, 3.0e2, _P, _P), 1.0e-2, 10.0),
    ("phi 1/20 urad, rate 3x, r_d 1000 (default)", (5.0e4, 3.0e2, _P, _P), 1.0e-2, 1.0e3),
    ("phi 1/3.3 urad", (3.0e5, 1.0e2, _P, _P), 1.0e-2, 0.0),
    ("pressures 1/2 mbar", (1.0e4, 1.0e2, 10 * _P, 10 * _P), 1.0e-2, 0.0),
)

HEADERS = [
    "controller / weights",
    "max error [mm]",
    "rms error [mm]",
    "p_M error moving [bar]",
    "valve change rms [V]",
    "IPOPT iterations median / limit hits",
    "NMPC median [ms]",
]


def _row(label: str, r: dict[str, Any]) -> list[str]:
    m, st = r["metrics"], r["controller_stats"]
    its = (
        f"{st['ipopt_iterations_median']:.0f} / {st['ipopt_iteration_limit']}"
        if "ipopt_failures" in st
        else "-"
    )
    return [
        label,
        fmt(1e3 * m["max_position_error_m"], ".3f"),
        fmt(1e3 * m["rms_position_error_m"], ".3f"),
        fmt(m["max_mean_pressure_error_moving_bar"], ".3f"),
        fmt(r["valve_activity"]["rms_voltage_change_v"], ".3f"),
        its,
        fmt(1e3 * r["nmpc_time"]["median_s"], ".3f"),
    ]


def main(argv: Sequence[str] | None = None) -> int:
    """Run every weight set, print the table, write JSON and markdown; returns the exit code."""
    p = argparse.ArgumentParser(prog="python -m benchmarks.peer_tuning", description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--scenario", default="nominal", help="built-in scenario name or .toml file (default: nominal)"
    )
    p.add_argument(
        "--quick", action="store_true", help=f"{QUICK_S} s per weight set, to check the script runs"
    )
    add_output_args(p, "peer_tuning")
    args = p.parse_args(argv)
    try:
        full = prepare(resolve_source(args.scenario))
    except ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    duration = min(QUICK_S if args.quick else TASK_S, full.scenario.duration_s)
    prepared = dataclasses.replace(full, scenario=full.scenario.with_overrides(duration_s=duration))
    cfg = prepared.config
    print(f"Task: scenario '{prepared.scenario.name}', first {duration:g} s; M = {cfg.horizon}", flush=True)
    t0 = time.perf_counter()
    rows, runs = [], {}
    project = run_case(prepared, Controller(cfg, prepared.reference))
    rows.append(_row("project NMPC", project))
    runs["project NMPC"] = project
    for label, weights, r, rd in WEIGHT_SETS:
        peer_cfg = PeerConfig(
            horizon=cfg.horizon,
            sample_time=cfg.sample_time,
            state_weight=weights,
            input_weight=r,
            rate_weight=rd,
        )
        res = run_case(prepared, PeerController(cfg, prepared.reference, peer=peer_cfg))
        rows.append(_row(f"peer: {label}", res))
        runs[label] = res
        print(f"  {label}: done", flush=True)
    for res in runs.values():
        res.pop("_raw", None)
    info = machine_info()
    print()
    print(text_table(HEADERS, rows))
    print(f"\nMachine: {machine_line(info)}")
    result = {
        "task": {"scenario": prepared.scenario.name, "simulated_s": duration, "horizon": cfg.horizon},
        "weight_sets": [
            {"label": w[0], "state_weight": w[1], "input_weight": w[2], "rate_weight": w[3]}
            for w in WEIGHT_SETS
        ],
        "runs": runs,
        "table": rows,
        "benchmark_wall_time_s": time.perf_counter() - t0,
        "machine": info,
    }
    md = "\n".join(
        [
            f"Measured by `python -m benchmarks.peer_tuning` on the first {duration:g} s of scenario "
            f"'{prepared.scenario.name}' (one stroke), M = {cfg.horizon}.",
            "",
            markdown_table(HEADERS, rows),
            "",
            f"Machine: {machine_line(info)}.",
        ]
    )
    write_json(args.json_out, result)
    write_text(args.md_out, md)
    print(f"Wrote {args.json_out} and {args.md_out}")
    failed = [k for k, v in runs.items() if v["diverged"]]
    if failed:
        print(f"error: runs failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
