"""Write the benchmark table of ``docs/results.md`` from the benchmark scripts' JSON results.

Run from the repository root after the benchmark scripts::

    python -m benchmarks.readme_table            # rewrites the block between the markers in docs/results.md
    python -m benchmarks.readme_table --print    # only print the block

The block between ``<!-- BENCHMARKS:START -->`` and ``<!-- BENCHMARKS:END -->`` in docs/results.md is
replaced by a small table of the headline figures of ``benchmarks/results/{nmpc_step,twin_step,closed_loop,
peer_ipopt,peers,sweep_throughput,rollout_scaling,cold_start,command_wall}.json`` and the machine each was
measured on. A result file that is missing leaves its rows out.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from benchmarks.common import RESULTS_DIR, machine_line, markdown_table, write_text

#: The page that holds the block (the module and its ``--readme`` option keep their names).
README = Path(__file__).resolve().parent.parent / "docs" / "results.md"
START, END = "<!-- BENCHMARKS:START -->", "<!-- BENCHMARKS:END -->"


def _load(name: str) -> dict[str, Any] | None:
    path = RESULTS_DIR / f"{name}.json"
    return json.loads(path.read_text()) if path.is_file() else None


def _ms(seconds: float) -> str:
    return f"{seconds * 1e3:.3f} ms"


def _errors_mm(metrics: dict[str, Any]) -> str:
    moving, steady = metrics["max_position_error_moving_m"], metrics["max_position_error_steady_m"]
    return f"{moving * 1e3:.3f} / {steady * 1e3:.3f} mm"


def rows() -> tuple[list[list[str]], list[str]]:
    """Table rows (what, figure, script) and the machine lines of the results found."""
    out: list[list[str]] = []
    machines: list[str] = []
    nmpc = _load("nmpc_step")
    if nmpc is not None:
        m75 = next(r for r in nmpc["results"] if r["horizon"] == 75)
        ex = m75["exact"]
        timing = f"{_ms(ex['median_s'])} / {_ms(ex['p99_s'])} / {_ms(ex['max_s'])}"
        out.append(["NMPC step, M = 75: median / p99 / max", timing, "nmpc_step"])
        fd = f"{m75['fd_over_exact_median']:.2f}x"
        out.append(["finite-difference A_i, B_i (the paper's variant) / exact", fd, "nmpc_step"])
        machines.append(machine_line(nmpc["machine"]))
    twin = _load("twin_step")
    if twin is not None:
        r = twin["results"]
        what = (
            "twin: mj_step without / with the Python / with the native callbacks; 2 ms period "
            f"({r['substeps_per_period']} steps) Python / native"
        )
        bare = r["mj_step_bare_median_s"] * 1e6
        py, nat = r["mj_step_python_median_s"] * 1e6, r["mj_step_native_median_s"] * 1e6
        periods = r["period_python_median_s"] * 1e6, r["period_native_median_s"] * 1e6
        figure = f"{bare:.1f} / {py:.1f} / {nat:.1f} us; {periods[0]:.0f} / {periods[1]:.0f} us"
        out.append([what, figure, "twin_step"])
        machines.append(machine_line(twin["machine"]))
    loop = _load("closed_loop")
    if loop is not None:
        s = loop["summary"]
        rtf = s["headless"]["real_time_factor_median"], s["rerun"]["real_time_factor_median"]
        figure = f"{rtf[0]:.1f} / {rtf[1]:.1f} (recording adds {100 * s['rerun_overhead']:.1f} %)"
        what = "nominal scenario closed loop: real-time factor headless / with Rerun recording"
        out.append([what, figure, "closed_loop"])
        machines.append(machine_line(loop["machine"]))
    peer = _load("peer_ipopt")
    if peer is not None:
        ours, theirs = peer["project"]["nmpc_time"]["median_s"], peer["peer"]["nmpc_time"]["median_s"]
        figure = f"{_ms(ours)} / {_ms(theirs)} ({theirs / ours:.0f}x faster)"
        out.append(["NMPC step median: this project / CasADi + IPOPT peer", figure, "peer_ipopt"])
        figure = f"{_errors_mm(peer['project']['metrics'])} vs {_errors_mm(peer['peer']['metrics'])}"
        out.append(["max position error moving / steady: this project vs peer", figure, "peer_ipopt"])
        machines.append(machine_line(peer["machine"]))
    peers = _load("peers")
    if peers is not None:
        for case in dict.fromkeys(r["case"] for r in peers["rows"]):
            rows_c = [r for r in peers["rows"] if r["case"] == case]
            names = " / ".join(r["kind"] for r in rows_c)
            calls = " / ".join(f"{1e6 * r['nmpc_time']['median_s']:.0f}" for r in rows_c)
            errs = " / ".join(f"{1e3 * r['max_moving_m']:.3f}" for r in rows_c)
            solver = [
                f"{r['kind']} {1e6 * r['solver_time']['median_s']:.0f}"
                for r in rows_c
                if r.get("solver_time")
            ]
            out.append([f"{case}: NMPC call median, {names}", f"{calls} us", "peers"])
            out.append([f"{case}: peers' solver call alone, median", ", ".join(solver) + " us", "peers"])
            out.append([f"{case}: max position error moving, {names}", f"{errs} mm", "peers"])
            ratio = peers["ratios"].get(case, {})
            if "rti_over_paper_median" in ratio:
                figure = f"{ratio['rti_over_paper_median']:.2f}"
                if "rti_over_hpipm_solver_median" in ratio:
                    figure += f"; {ratio['rti_over_hpipm_solver_median']:.3f}"
                out.append([f"{case}: rti median / paper median; / HPIPM solver median", figure, "peers"])
        machines.append(machine_line(peers["machine"]))
    sweep = _load("sweep_throughput")
    if sweep is not None:
        r = sweep["results"]["median_samples_per_min"]
        speedup = sweep["results"]["speedup_local_2_over_1"]
        figure = f"{r['local_x1']:.0f} / {r['local_x2']:.0f} / {r['dask_x2']:.0f} per minute ({speedup:.2f}x)"
        what = "sweep throughput, full nominal runs: 1 / 2 local workers / 2 Dask workers"
        out.append([what, figure, "sweep_throughput"])
        machines.append(machine_line(sweep["machine"]))
    roll = _load("rollout_scaling")
    if roll is not None:
        r = roll["results"]
        one, two = r["cases"]["1 thread"]["periods_per_s"], r["cases"]["2 threads"]["periods_per_s"]
        figure = f"{one:.0f} / {two:.0f} periods per s ({r['speedup_2_over_1']:.2f}x)"
        what = f"batched open-loop rollouts ({r['trajectories']} x {r['periods']} periods): 1 / 2 threads"
        out.append([what, figure, "rollout_scaling"])
        machines.append(machine_line(roll["machine"]))
    cold = _load("cold_start")
    if cold is not None:
        results = cold["results"]
        label = results.get("label") if isinstance(results, dict) else None
        found = results["rows"] if isinstance(results, dict) else results
        # this checkout's rows (a run with --against holds another checkout's too)
        by = {(r["method"], r["case"]): r for r in found if r.get("code", label) == label}
        methods = [m for m in ("paper", "rti") if (m, "cold") in by and (m, "warm") in by]
        if methods:

            def _cold_figure(m: str) -> str:
                warm, empty = by[(m, "warm")], by[(m, "cold")]
                key = "process_wall_s" if "process_wall_s" in warm else "total_s"
                text = f"{m} {warm[key]:.1f} / {empty[key]:.1f} s"
                if "process_cpu_s" in warm:
                    text += f" wall, {warm['process_cpu_s']:.1f} / {empty['process_cpu_s']:.1f} s CPU"
                    text += f" ({empty['own_cpu_s']:.1f} s of it in the run's process)"
                elif "cpu_total_s" in warm and "cpu_total_s" in empty:
                    text += f" wall, {warm['cpu_total_s']:.1f} / {empty['cpu_total_s']:.1f} s CPU"
                return text

            load = results.get("load_average_1min") if isinstance(results, dict) else None
            at = f" (at a 1-minute load of {min(load):.1f} to {max(load):.1f})" if load else ""
            figure = "; ".join(_cold_figure(m) for m in methods) + at
            what = "fresh process: start-up and nominal run, kernel cache filled / empty"
            out.append([what, figure, "cold_start"])
            machines.append(machine_line(cold["machine"]))
    wall = _load("command_wall")
    if wall is not None:
        by = {r["command"]: r for r in wall["results"]["rows"] if "code" not in r}  # not an --against row
        run, refused = by.get("run nominal --out DIR"), by.get("run nominal --mass-kg -1 (refused)")
        python = by.get("python -c pass")
        if run is not None and refused is not None and python is not None:
            load = wall["results"].get("load_average_1min")
            at = f" at a 1-minute load of {max(load):.1f}" if load else ""
            own = run.get("own_cpu_median_s")
            alone = f" ({own:.2f} s of it in the command's process, up to its exit handlers)" if own else ""
            figure = (
                f"{run['wall_median_s']:.2f} s wall{at}, {run['cpu_median_s']:.2f} s CPU{alone}; refused "
                f"(--mass-kg -1) {refused['cpu_median_s']:.2f} s CPU (Python alone "
                f"{python['cpu_median_s']:.2f} s)"
            )
            what = "`pam-axis run nominal --out DIR` as a whole process, kernel cache filled (median)"
            out.append([what, figure, "command_wall"])
            machines.append(machine_line(wall["machine"]))
    return out, machines


def block() -> str:
    """Render the markdown block that goes between the markers."""
    table, machines = rows()
    if not table:
        return "No benchmark results yet: run the scripts in `benchmarks/`."
    text = markdown_table(["what", "measured", "script (`python -m benchmarks.<name>`)"], table)
    distinct = sorted({line.split("; measured")[0] for line in machines})
    text += "\n\nMachine: " + "; ".join(distinct) + "."
    return text


def main(argv: list[str] | None = None) -> int:
    """Print the block, or write it into docs/results.md between the markers."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--print", action="store_true", help="print the block instead of editing docs/results.md"
    )
    parser.add_argument(
        "--readme", type=Path, default=README, help="the page to edit (default: the repo's docs/results.md)"
    )
    args = parser.parse_args(argv)
    text = block()
    if args.print:
        print(text)
        return 0
    readme = args.readme.read_text()
    if START not in readme or END not in readme:
        print(f"{args.readme}: markers {START} / {END} not found", file=sys.stderr)
        return 2
    head, rest = readme.split(START, 1)
    _, tail = rest.split(END, 1)
    write_text(args.readme, f"{head}{START}\n{text}\n{END}{tail}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
