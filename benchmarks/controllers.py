"""One table of the controllers on nominal, 43 kg and the payload step.

Paper-literal, paper, paper + mass estimate, rti, rti + mass estimate (and the CasADi + IPOPT peer from
``benchmarks/results/peer_ipopt.json``).

Run from the repository root::

    python -m benchmarks.controllers            # 5 configurations x 3 scenarios, 2 worker processes
    python -m benchmarks.controllers --quick    # 0.6 s of each (keeps the script from rotting)

Per run: maximum position error while moving / at rest, mean-pressure errors, the NMPC step median / p99 as
the closed loop measures it (wall time of the NMPC part of each sample, in the worker process), and for the
runs
with the mass estimate the final estimate, the maximum error after the first stroke (t >= 1.5 s: the estimate
has converged) and, for the payload step, the time from the first motion after the step until the estimate
stays within 5 % of the true 43 kg. The peer row is copied from its own benchmark (nominal only, it takes
hundreds of times the project's compute time per step; run ``python -m benchmarks.peer_ipopt`` first to
refresh it).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from benchmarks.common import (
    RESULTS_DIR,
    add_output_args,
    fmt,
    machine_info,
    machine_line,
    markdown_table,
    text_table,
    write_json,
    write_text,
)

#: (label, ControllerConfig overrides).
CONFIGS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("paper-literal", {"preset": "paper_literal"}),
    ("paper", {}),
    ("paper + mass est.", {"mass_estimation": True}),
    ("rti", {"method": "rti"}),
    ("rti + mass est.", {"method": "rti", "mass_estimation": True}),
)
#: (label, built-in scenario, carriage-mass override).
CASES = (("nominal", "nominal", None), ("43 kg", "nominal", 43.0), ("payload step", "payload_step", None))
PAYLOAD_KG = 43.0


def _overrides(cfg: dict[str, Any]) -> dict[str, Any]:
    from dataclasses import fields

    from pam_axis.control.config import ControllerConfig

    cfg = dict(cfg)
    if cfg.pop("preset", None) == "paper_literal":
        lit, dflt = ControllerConfig.paper_literal(), ControllerConfig()
        cfg = {
            f.name: getattr(lit, f.name) for f in fields(lit) if getattr(lit, f.name) != getattr(dflt, f.name)
        }
    return cfg


def run_case(job: tuple[str, dict[str, Any], str, str, float | None, float | None]) -> dict[str, Any]:
    """One closed-loop run; returns its row (numbers SI)."""
    label, cfg, case, name, mass, duration = job
    from pam_axis.scenarios.closed_loop.runner import run_scenario
    from pam_axis.scenarios.schema.scenario import load_builtin

    sc = load_builtin(name)
    if mass is not None:
        sc = sc.with_overrides(carriage_mass_kg=mass)
    if duration is not None:
        sc = sc.with_overrides(duration_s=duration)
    t0 = time.perf_counter()
    r = run_scenario(sc, controller=_overrides(cfg))
    m, s = r.metrics, r.series
    t, e = s["t_s"], np.abs(s["z_m"] - s["z_ref_m"])
    mh = s["carriage_mass_hat_kg"]
    row: dict[str, Any] = {
        "config": label,
        "case": case,
        "diverged": m["diverged"],
        "error": m["error"],
        "max_moving_m": m["max_position_error_moving_m"],
        "max_steady_m": m["max_position_error_steady_m"],
        "p_mean_moving_bar": m["max_mean_pressure_error_moving_bar"],
        "p_mean_steady_bar": m["max_mean_pressure_error_steady_bar"],
        "step_median_s": m["nmpc_step_time_median_s"],
        "step_p99_s": m["nmpc_step_time_p99_s"],
        "max_after_first_stroke_m": float(e[t >= 1.5].max()) if np.any(t >= 1.5) else None,
        "final_mass_estimate_kg": float(mh[-1]) if cfg.get("mass_estimation") else None,
        "fallbacks": m["controller_stats"].get("cholesky_fallbacks"),
        "wall_s": time.perf_counter() - t0,
    }
    if cfg.get("mass_estimation") and case == "payload step":
        zr = s["z_ref_m"]
        moving = np.r_[False, np.abs(np.diff(zr)) > 1e-9]
        after = np.nonzero(moving & (t > 4.5))[0]
        if after.size:
            t_move = t[after[0]]
            bad = np.nonzero(np.abs(mh - PAYLOAD_KG) > 0.05 * PAYLOAD_KG)[0]
            t_ok = t[bad[-1] + 1] if bad.size and bad[-1] + 1 < t.size else (t[0] if not bad.size else None)
            row["mass_within_5pct_after_motion_s"] = None if t_ok is None else float(t_ok - t_move)
    return row


def main(argv: list[str] | None = None) -> int:
    """Run the comparison and write its tables; returns the exit code."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="0.6 s of each run")
    p.add_argument("--workers", type=int, default=2)
    add_output_args(p, "controllers")
    args = p.parse_args(argv)
    duration = 0.6 if args.quick else None
    jobs = [(lab, cfg, case, name, mass, duration) for lab, cfg in CONFIGS for case, name, mass in CASES]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        rows = list(pool.map(run_case, jobs))
    peer_file = RESULTS_DIR / "peer_ipopt.json"
    peer = None
    if peer_file.is_file():
        pm = json.loads(peer_file.read_text())["peer"]["metrics"]
        peer = {
            "config": "IPOPT peer (from peer_ipopt.json)",
            "case": "nominal",
            "diverged": False,
            "max_moving_m": pm["max_position_error_moving_m"],
            "max_steady_m": pm["max_position_error_steady_m"],
            "p_mean_moving_bar": pm["max_mean_pressure_error_moving_bar"],
            "p_mean_steady_bar": pm["max_mean_pressure_error_steady_bar"],
            "step_median_s": pm["nmpc_step_time_median_s"],
            "step_p99_s": pm["nmpc_step_time_p99_s"],
        }
    headers = ["config", "case", "moving mm", "steady mm", "after 1st stroke mm", "p_M mov/rest bar",
               "step median / p99 us", "m_hat kg", "5 % after s"]  # fmt: skip
    table = []
    for r in rows + ([peer] if peer else []):
        table.append([
            r["config"], r["case"] + (" (diverged)" if r.get("diverged") else ""),
            fmt(1e3 * r["max_moving_m"], ".3f"), fmt(1e3 * r["max_steady_m"], ".3f"),
            fmt(None if r.get("max_after_first_stroke_m") is None
                else 1e3 * r["max_after_first_stroke_m"], ".3f"),
            f"{fmt(r['p_mean_moving_bar'], '.3f')} / {fmt(r['p_mean_steady_bar'], '.3f')}",
            f"{fmt(1e6 * r['step_median_s'], '.0f')} / {fmt(1e6 * r['step_p99_s'], '.0f')}",
            fmt(r.get("final_mass_estimate_kg"), ".1f"), fmt(r.get("mass_within_5pct_after_motion_s"), ".2f"),
        ])  # fmt: skip
    info = machine_info()
    print(text_table(headers, table))
    print(machine_line(info))
    payload = {"rows": rows, "peer": peer, "machine": info, "wall_time_s": time.perf_counter() - t0,
               "quick": bool(args.quick)}  # fmt: skip
    write_json(args.json_out, payload)
    write_text(args.md_out, markdown_table(headers, table) + "\n\n" + machine_line(info))
    return 0


if __name__ == "__main__":
    sys.exit(main())
