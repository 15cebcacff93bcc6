"""The rig link in real time on this machine: ``pam-axis serve --pace realtime`` against ``pam-axis control``.

Per case two processes talk over 127.0.0.1 (the twin as the rig, the controller), as a user runs them.
Reported per run: the share of samples whose command was applied within its period, the round trip from
readings sent to command taken (median / p99 / max, measured by the rig), the controller's compute time, the
twin's period jitter, lost / late / duplicated datagrams, whether the watchdog tripped, and the tracking from
the sensors against the offline run of the same scenario (``pam-axis run``, in simulated time). Targets at
2 ms: >= 99.9 % in time, round trip p99 <= 0.5 ms, no watchdog trip, tracking within 1.3x of the offline
run's. The faster sample times (1 ms, 0.5 ms) show how fast the loop can go here.

``--quick`` runs one short nominal case (CI: the script runs end to end).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from benchmarks.common import add_output_args, fmt, machine_info, report

LISTENING = "listening on "


def _scenario_file(name: str, sample_time_s: float, duration_s: float | None, folder: Path) -> Path:
    from pam_axis.scenarios.schema.scenario import dump_scenario, load_builtin

    scenario = load_builtin(name)
    scenario = scenario.replace(
        controller=dataclasses.replace(scenario.controller, sample_time_s=sample_time_s),
        name=f"{name}_{round(sample_time_s * 1e6)}us",
    )
    if duration_s is not None:
        scenario = scenario.with_overrides(duration_s=duration_s)
    path = folder / f"{scenario.name}.toml"
    path.write_text(dump_scenario(scenario))
    return path


def _offline(path: Path) -> dict[str, Any]:
    from pam_axis.bridge.client import measured_series
    from pam_axis.scenarios.closed_loop.runner import run_scenario
    from pam_axis.scenarios.outputs.metrics import compute_metrics
    from pam_axis.scenarios.schema.scenario import load_scenario_file

    result = run_scenario(load_scenario_file(path))
    return compute_metrics(measured_series(result.series))


def _cmd(*args: str) -> list[str]:
    return [sys.executable, "-m", "pam_axis", *args]


def _one_run(scenario: Path, folder: Path, pinned: bool) -> dict[str, Any]:
    serve_extra = ["--cpu", "0", "--sched-fifo"] if pinned else []
    control_extra = ["--cpu", "1", "--sched-fifo"] if pinned else []
    serve = subprocess.Popen(
        _cmd("serve", str(scenario), "--listen", "127.0.0.1:0", "--pace", "realtime", "--wait-s", "300",
             "--out", str(folder / "serve"), *serve_extra),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )  # fmt: skip
    assert serve.stdout is not None
    line = serve.stdout.readline()
    if LISTENING not in line:
        raise RuntimeError(f"serve did not start: {line} {serve.stderr.read() if serve.stderr else ''}")
    address = line.split(LISTENING, 1)[1].split()[0]
    control = subprocess.run(
        _cmd("control", str(scenario), "--rig", address, "--out", str(folder / "control"), *control_extra),
        capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    serve.communicate(timeout=120)
    rig = json.loads((folder / "serve" / "metrics.json").read_text())["link"]
    ctl = json.loads((folder / "control" / "metrics.json").read_text())
    samples = max(rig["samples"] - 1, 1)  # the last readings only say "finished"
    return {
        "serve_exit": serve.returncode,
        "control_exit": control.returncode,
        "control_stop": ctl["stop"],
        "in_time_fraction": 1.0 - rig["missed_period"] / samples,
        "round_trip_median_s": rig["round_trip_median_s"],
        "round_trip_p99_s": rig["round_trip_p99_s"],
        "round_trip_max_s": rig["round_trip_max_s"],
        "period_jitter_p99_s": rig["period_jitter_p99_s"],
        "compute_p99_s": ctl["link"]["compute_time_p99_s"],
        "lost": rig["lost"] + ctl["link"]["lost"],
        "late": rig["late"],
        "duplicated": rig["duplicated"] + ctl["link"]["duplicated"],
        "watchdog": rig["safe_state"],
        "moving_error_m": ctl.get("max_position_error_moving_m", float("nan")),
        "steady_error_m": ctl.get("max_position_error_steady_m", float("nan")),
        "sched_fifo": bool(rig["process"]["sched_fifo"]) and bool(ctl["link"]["process"]["sched_fifo"]),
        "load_1min": os.getloadavg()[0],
    }


def main(argv: list[str] | None = None) -> int:
    """Run the cases and print / write the table."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="one short nominal case")
    parser.add_argument("--repeats", type=int, default=3, help="runs per 2 ms case (default 3)")
    add_output_args(parser, "bridge")
    args = parser.parse_args(argv)
    info = machine_info()
    if args.quick:
        cases = [("nominal", 0.002, 1.0, 1, False)]
    else:
        cases = [
            ("nominal", 0.002, None, args.repeats, False),
            ("nominal", 0.002, None, args.repeats, True),
            ("mass_change", 0.002, None, args.repeats, False),
            ("mass_change", 0.002, None, args.repeats, True),
            ("nominal", 0.001, None, 1, False),
            ("nominal", 0.001, None, 1, True),
            ("nominal", 0.0005, None, 1, True),
        ]
    rows, results = [], []
    with tempfile.TemporaryDirectory(prefix="pam-axis-bridge-") as tmp:
        folder = Path(tmp)
        for name, ts, duration, repeats, pinned in cases:
            scenario = _scenario_file(name, ts, duration, folder)
            offline = _offline(scenario)
            for k in range(repeats):
                run_dir = folder / f"{scenario.stem}-{k}-{int(pinned)}"
                t0 = time.perf_counter()
                r = _one_run(scenario, run_dir, pinned)
                r.update(
                    scenario=name, sample_time_s=ts, run=k + 1, pinned_fifo=pinned,
                    wall_s=time.perf_counter() - t0,
                    offline_moving_error_m=offline["max_position_error_moving_m"],
                    offline_steady_error_m=offline["max_position_error_steady_m"],
                )  # fmt: skip
                r["tracking_ratio"] = r["moving_error_m"] / r["offline_moving_error_m"]
                results.append(r)
                rows.append([
                    name, f"{1e3 * ts:g}", str(k + 1), "yes" if pinned else "no",
                    f"{100 * r['in_time_fraction']:.2f} %",
                    f"{fmt(1e3 * r['round_trip_median_s'])} / {fmt(1e3 * r['round_trip_p99_s'])} / "
                    f"{fmt(1e3 * r['round_trip_max_s'])}",
                    fmt(1e3 * r["compute_p99_s"]), fmt(1e3 * r["period_jitter_p99_s"]),
                    f"{r['lost']} / {r['late']} / {r['duplicated']}",
                    "no" if r["watchdog"] is None else "TRIPPED",
                    f"{fmt(1e3 * r['moving_error_m'])} ({fmt(1e3 * r['offline_moving_error_m'])})",
                    f"{r['tracking_ratio']:.2f}", f"{r['load_1min']:.2f}",
                ])  # fmt: skip
    headers = [
        "scenario", "T_s ms", "run", "pinned+FIFO", "in time", "round trip med / p99 / max ms",
        "compute p99 ms", "jitter p99 ms", "lost / late / dup", "watchdog",
        "moving error mm (offline)", "ratio", "load",
    ]  # fmt: skip
    note = (
        "Targets at 2 ms: in time >= 99.90 %, round trip p99 <= 0.5 ms, no watchdog trip, ratio <= 1.3 "
        "(moving position error from the sensors against the offline run of the same scenario). "
        "'pinned+FIFO': serve on CPU 0 and control on CPU 1 with SCHED_FIFO."
    )
    report(args, info, headers, rows, note, results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
