"""The nominal scenario end to end, without and with a Rerun recording: wall time, real-time factor, memory.

Two cases, measured in one process with interleaved repeats (AB, BA, AB, ...) after a warm-up run of each:

- ``headless``: :func:`pam_axis.scenarios.closed_loop.runner.run_prepared` (twin + controller + metrics), no
  recording;
- ``rerun``: the same run, then the whole run logged into a Rerun recording saved to a temporary ``.rrd`` file
  exactly as ``pam-axis run --save`` does it (:func:`pam_axis.scenarios.rerun.log.open_recording` with a file
  sink, :func:`pam_axis.scenarios.rerun.log.log_run`, the file committed on close).

Wall time is from the start of the closed loop to the committed file (the scenario is planned once, before).
Real-time factor = simulated time / wall time. Reported: the median per case, the ratio of the medians and the
median of the per-repeat ratios (rerun / headless).

Peak memory is the peak resident set size (``VmHWM``, see :func:`peak_rss_bytes`) of a FRESH child process per
case that imports everything, runs the case twice and exits: the whole process (Python, numpy, MuJoCo, numba,
Rerun), and how much that peak grew during the first and during the second run.

Run from the repository root::

    python -m benchmarks.closed_loop                 # nominal scenario, 7 repeats per case
    python -m benchmarks.closed_loop --profile       # plus a cProfile of one headless run
    python -m benchmarks.closed_loop --quick         # tiny configuration (what the tests run)
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import resource
import subprocess
import sys
import tempfile
import time
import uuid
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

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
from benchmarks.loop_profile import profile_run, time_split
from pam_axis.scenarios.closed_loop.runner import Prepared, prepare, run_prepared
from pam_axis.scenarios.rerun import log as rerun_log
from pam_axis.scenarios.schema.scenario import ScenarioError, resolve_source

CASES = ("headless", "rerun")
#: Targets: real-time factor of the nominal run headless and with a Rerun recording, and the extra wall time
#: a recording may add.
TARGET_RTF = 25.0
TARGET_RTF_RERUN = 20.0
TARGET_RERUN_OVERHEAD = 0.10
#: --quick: simulated time, s, and repeats.
QUICK_DURATION_S = 0.3
QUICK_REPEATS = 2
REPO = Path(__file__).resolve().parents[1]


def run_case(prepared: Prepared, case: str, rrd_dir: Path) -> dict[str, Any]:
    """One end-to-end run of ``case``; returns wall time, simulated time, real-time factor and a status."""
    if case not in CASES:
        raise ValueError(f"case {case!r} is not one of {CASES}")
    scenario = prepared.scenario
    rrd_path = rrd_dir / f"{scenario.name}-{uuid.uuid4().hex[:8]}.rrd"
    t0 = time.perf_counter()
    if case == "headless":
        result = run_prepared(prepared)
        wall = time.perf_counter() - t0
        recording_s, rrd_bytes = 0.0, 0
    else:
        recording = rerun_log.open_recording(argparse.Namespace(save=str(rrd_path)), name=scenario.name)
        assert recording is not None
        t_open = time.perf_counter() - t0
        with recording:
            result = run_prepared(prepared)
            t_log = time.perf_counter()
            rerun_log.log_run(
                recording.rec, result.series, prepared.plant, scenario_properties=scenario.to_dict()
            )
        t_end = time.perf_counter()
        wall = t_end - t0
        recording_s = t_open + (t_end - t_log)  # opening the file sink + logging + closing the file
        rrd_bytes = rrd_path.stat().st_size
        rrd_path.unlink()
    sim = float(result.metrics["sim_time_s"])
    return {
        "case": case,
        "wall_time_s": wall,
        "loop_wall_time_s": result.wall_time_s,
        "recording_s": recording_s,
        "sim_time_s": sim,
        "real_time_factor": sim / wall,
        "diverged": result.diverged,
        "error": result.error,
        "rrd_bytes": rrd_bytes,
        "max_position_error_m": result.metrics["max_position_error_m"],
        # Without profiler overhead: the share of the closed loop's wall time spent in the NMPC kernel.
        "nmpc_share_of_loop": float(np.sum(result.series["nmpc_time_s"]) / result.wall_time_s),
    }


def peak_rss_bytes() -> int:
    """Peak resident set size of this process, bytes: ``VmHWM`` of ``/proc/self/status``.

    Not ``getrusage(RUSAGE_SELF).ru_maxrss``: on Linux that value survives fork + exec, so a child started by
    a large parent reports at least the parent's peak. ``VmHWM`` belongs to the process's own address space.
    Where ``/proc`` does not exist, ``ru_maxrss`` is the fallback (KiB on Linux, bytes on macOS).
    """
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return int(rss if sys.platform == "darwin" else rss * 1024)


def memory_child(scenario_source: str, duration_s: float | None, case: str) -> dict[str, Any]:
    """Inside a fresh child: imports done, run ``case`` twice; peak RSS after the imports and after each run.

    The first run's growth includes one-time costs (MuJoCo model compile, loading the compiled kernels); the
    second run's growth is what each further run costs (zero when nothing accumulates).
    """
    prepared = _prepare(scenario_source, duration_s)
    after_imports = peak_rss_bytes()
    with tempfile.TemporaryDirectory(prefix="pam-axis-bench-") as tmp:
        first = run_case(prepared, case, Path(tmp))
        after_first = peak_rss_bytes()
        second = run_case(prepared, case, Path(tmp))
        after_second = peak_rss_bytes()
    return {
        "case": case,
        "peak_rss_bytes": after_second,
        "peak_rss_after_imports_bytes": after_imports,
        "first_run_growth_bytes": after_first - after_imports,
        "second_run_growth_bytes": after_second - after_first,
        "diverged": first["diverged"] or second["diverged"],
    }


def measure_memory(scenario_source: str, duration_s: float | None, case: str) -> dict[str, Any]:
    """Run ``python -m benchmarks.closed_loop --memory-child CASE`` in a fresh process; its report."""
    cmd = [
        sys.executable,
        "-m",
        "benchmarks.closed_loop",
        "--memory-child",
        case,
        "--scenario",
        scenario_source,
    ]
    if duration_s is not None:
        cmd += ["--duration-s", repr(duration_s)]
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, check=False, timeout=600)
    if proc.returncode != 0:
        raise RuntimeError(
            f"memory child for {case!r} failed ({proc.returncode}): {proc.stderr.strip()[-2000:]}"
        )
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _prepare(source: str, duration_s: float | None) -> Prepared:
    prepared = prepare(resolve_source(source))
    if duration_s is not None and duration_s < prepared.scenario.duration_s:
        prepared = dataclasses.replace(
            prepared, scenario=prepared.scenario.with_overrides(duration_s=duration_s)
        )
    return prepared


def summarize(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Medians per case and the rerun / headless ratios (of the medians and per repeat)."""
    out: dict[str, Any] = {}
    for case in CASES:
        walls = np.array([r["wall_time_s"] for r in runs if r["case"] == case])
        rtfs = np.array([r["real_time_factor"] for r in runs if r["case"] == case])
        out[case] = {
            "wall_time_median_s": float(np.median(walls)),
            "wall_time_min_s": float(walls.min()),
            "real_time_factor_best": float(rtfs.max()),
            "wall_time_max_s": float(walls.max()),
            "real_time_factor_median": float(np.median(rtfs)),
            "repeats": int(walls.size),
        }
    pairs = [(a["wall_time_s"], b["wall_time_s"]) for a, b in zip(runs[0::2], runs[1::2], strict=True)]
    per_repeat = [
        (r / h) if ca["case"] == "headless" else (h / r) for (h, r), ca in zip(pairs, runs[0::2], strict=True)
    ]
    out["rerun_over_headless_of_medians"] = (
        out["rerun"]["wall_time_median_s"] / out["headless"]["wall_time_median_s"]
    )
    out["rerun_over_headless_per_repeat_median"] = float(np.median(per_repeat))
    out["rerun_over_headless_per_repeat"] = per_repeat
    out["nmpc_share_of_loop_median"] = float(np.median([r["nmpc_share_of_loop"] for r in runs]))
    out["rerun_logging_median_s"] = float(np.median([r["recording_s"] for r in runs if r["case"] == "rerun"]))
    # Both cases run the same loop; the recording's cost is measured directly in every rerun repeat.
    out["rerun_overhead"] = out["rerun_logging_median_s"] / out["headless"]["wall_time_median_s"]
    return out


def _mib(b: float) -> str:
    return f"{b / 2**20:.1f}"


def table_rows(summary: dict[str, Any], memory: dict[str, dict[str, Any]]) -> list[list[str]]:
    """Rows of the result table, one per case."""
    rows = []
    for case in CASES:
        s = summary[case]
        m = memory.get(case)
        is_rerun = case == "rerun"
        rows.append(
            [
                case,
                fmt(s["wall_time_median_s"], ".3f"),
                fmt(s["real_time_factor_median"], ".2f"),
                fmt(summary[case]["real_time_factor_best"], ".2f"),
                fmt(summary["rerun_logging_median_s"], ".3f") if is_rerun else "-",
                fmt(100 * summary["rerun_overhead"], ".1f") if is_rerun else "-",
                fmt(100 * (summary["rerun_over_headless_per_repeat_median"] - 1.0), ".1f")
                if is_rerun
                else "-",
                _mib(m["peak_rss_bytes"]) if m else "-",
                _mib(m["first_run_growth_bytes"]) if m else "-",
                _mib(m["second_run_growth_bytes"]) if m else "-",
            ]
        )
    return rows


HEADERS = [
    "case",
    "wall time median [s]",
    "real-time factor (median)",
    "real-time factor (best run)",
    "recording [s]",
    "recording / headless wall [%]",
    "paired wall ratio - 1 [%]",
    "peak RSS [MiB]",
    "RSS growth 1st run [MiB]",
    "RSS growth 2nd run [MiB]",
]


def verdicts(summary: dict[str, Any]) -> list[str]:
    """Check the targets of the issue: met or not."""
    rtf = summary["headless"]["real_time_factor_median"]
    over = summary["rerun_overhead"]
    logging = summary["rerun_logging_median_s"]
    best = summary["headless"]["real_time_factor_best"]
    headless = summary["headless"]["wall_time_median_s"]
    paired = summary["rerun_over_headless_per_repeat_median"]
    of_medians = summary["rerun_over_headless_of_medians"]
    return [
        f"Real-time factor without Rerun: {rtf:.2f} median, {best:.2f} in the best run "
        f"(target >= {TARGET_RTF:g}: {'met' if rtf >= TARGET_RTF else 'NOT met'}).",
        f"Rerun recording adds {100 * over:.1f} % wall time: opening the file sink, logging the run and "
        f"writing the .rrd file take {logging:.3f} s (median over the repeats), against {headless:.3f} s for "
        f"a headless run (target <= {100 * TARGET_RERUN_OVERHEAD:.0f} %: "
        f"{'met' if over <= TARGET_RERUN_OVERHEAD else 'NOT met'}). Whole-run wall times carry the machine's "
        f"noise: rerun / headless - 1 is {100 * (paired - 1.0):.1f} % as the median of back-to-back pairs, "
        f"{100 * (of_medians - 1.0):.1f} % as the ratio of the medians.",
        f"The NMPC kernel takes {100 * summary['nmpc_share_of_loop_median']:.0f} % of the closed loop's wall "
        "time (sum of its per-sample times); the rest is the twin (MuJoCo with the compiled muscle, valve, "
        "spool and friction callbacks), sensors, estimator, observer, valve inverse and the loop itself.",
        f"Real-time factor with Rerun recording: {summary['rerun']['real_time_factor_median']:.2f} median "
        f"(target >= {TARGET_RTF_RERUN:g}: "
        f"{'met' if summary['rerun']['real_time_factor_median'] >= TARGET_RTF_RERUN else 'NOT met'}).",
    ]


MEMORY_NOTE = (
    "- Peak RSS: `VmHWM` of a fresh child process per case that runs the case twice (the whole Python "
    "process); growth: of that peak over the first and the second run (the first includes the model compile "
    "and loading the compiled kernels)."
)


def markdown(result: dict[str, Any]) -> str:
    """Render the README snippet."""
    task = result["task"]
    lines = [
        f"Measured by `python -m benchmarks.closed_loop` on {task['description']}; "
        f"{task['repeats']} interleaved repeats per case, medians.",
        "",
        markdown_table(HEADERS, result["table"]),
        "",
        *[f"- {v}" for v in result["verdict"]],
        *([MEMORY_NOTE] if result["memory"] else []),
        "- Per headless sample (timestamps, no profiler): "
        + "; ".join(
            f"{k} {result['time_split']['per_sample_us'][k]:.0f} us ({100 * v:.0f} %)"
            for k, v in result["time_split"]["shares"].items()
        )
        + ".",
        "",
        f"Machine: {machine_line(result['machine'])}.",
    ]
    return "\n".join(lines)


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """Command line of the script."""
    p = argparse.ArgumentParser(prog="python -m benchmarks.closed_loop", description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--scenario", default="nominal", help="built-in scenario name or .toml file (default: nominal)"
    )
    p.add_argument(
        "--duration-s", type=float, default=None, help="shorten the scenario to this simulated time, s"
    )
    p.add_argument("--repeats", type=int, default=7, help="timed runs per case (default 7)")
    p.add_argument("--profile", action="store_true", help="also cProfile one headless run and print the top")
    p.add_argument(
        "--no-memory", action="store_true", help="skip the child processes that measure peak memory"
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help=f"tiny configuration ({QUICK_DURATION_S} s, {QUICK_REPEATS} repeats) to check the script",
    )
    p.add_argument("--memory-child", choices=CASES, help=argparse.SUPPRESS)
    add_output_args(p, "closed_loop")
    args = p.parse_args(argv)
    if args.quick:
        args.duration_s = (
            QUICK_DURATION_S if args.duration_s is None else min(args.duration_s, QUICK_DURATION_S)
        )
        args.repeats = min(args.repeats, QUICK_REPEATS)
    if args.duration_s is not None and not args.duration_s > 0.0:
        p.error(f"--duration-s {args.duration_s}: must be > 0")
    if args.repeats < 1:
        p.error(f"--repeats {args.repeats}: must be >= 1")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark, print the table, write JSON and markdown; returns the exit code."""
    args = parse_args(argv)
    if args.memory_child:
        print(json.dumps(memory_child(args.scenario, args.duration_s, args.memory_child)))
        return 0
    try:
        prepared = _prepare(args.scenario, args.duration_s)
        full_duration = prepare(resolve_source(args.scenario)).scenario.duration_s
    except ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    sc = prepared.scenario
    description = (
        f"scenario '{sc.name}' ({sc.duration_s:g} s simulated"
        + (f" of {full_duration:g} s, SHORTENED" if sc.duration_s < full_duration else "")
        + ")"
    )
    print(f"Task: {description}, {args.repeats} repeats per case", flush=True)
    t0 = time.perf_counter()
    runs: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="pam-axis-bench-") as tmp:
        for case in CASES:  # warm-up: JIT caches, Rerun's runtime
            run_case(prepared, case, Path(tmp))
        for i in range(args.repeats):
            order = CASES if i % 2 == 0 else CASES[::-1]
            for case in order:
                r = run_case(prepared, case, Path(tmp))
                runs.append(r)
                print(
                    f"  repeat {i + 1} {case:8s} {r['wall_time_s']:.3f} s  RTF {r['real_time_factor']:.2f}",
                    flush=True,
                )
    summary = summarize(runs)
    split = time_split(prepared)
    memory: dict[str, dict[str, Any]] = {}
    if not args.no_memory:
        for case in CASES:
            memory[case] = measure_memory(args.scenario, args.duration_s, case)
    profile = profile_run(prepared) if args.profile else None
    failed = [r for r in runs if r["diverged"]]
    result = {
        "task": {
            "description": description,
            "scenario": sc.name,
            "simulated_s": sc.duration_s,
            "scenario_duration_s": full_duration,
            "repeats": args.repeats,
        },
        "runs": runs,
        "summary": summary,
        "memory": memory,
        "memory_method": "peak RSS (VmHWM) of a fresh child process per case that runs it twice (whole "
        "process, bytes); growth of that peak during the first and the second run",
        "table": table_rows(summary, memory),
        "verdict": verdicts(summary),
        "time_split": split,
        "profile": profile,
        "benchmark_wall_time_s": time.perf_counter() - t0,
        "machine": machine_info(),
    }
    print()
    print(text_table(HEADERS, result["table"]))
    print()
    for v in result["verdict"]:
        print(v)
    split_rows = [
        [k, fmt(split["per_sample_us"][k], ".1f"), fmt(100 * v, ".1f")] for k, v in split["shares"].items()
    ]
    print("\nWhere a headless sample's wall time goes (timestamps, no profiler):")
    print(text_table(["part", "per sample [us]", "share [%]"], split_rows))
    print("  per call: " + ", ".join(f"{k} {v:.1f} us" for k, v in split["per_call_us"].items()))
    if profile is not None:
        print(f"\nProfile of one headless run ({profile['total_s']:.2f} s under cProfile), most own time:")
        prof_rows = [
            [r["function"], str(r["calls"]), fmt(r["own_s"], ".3f"), fmt(100 * r["own_share"], ".1f")]
            for r in profile["top_own_time"][:15]
        ]
        print(text_table(["function", "calls", "own time [s]", "share [%]"], prof_rows))
        area_rows = [
            [r["area"], fmt(r["own_s"], ".3f"), fmt(100 * r["own_share"], ".1f")] for r in profile["by_area"]
        ]
        print("\nOwn time by area:")
        print(text_table(["area", "own time [s]", "share [%]"], area_rows))
    print(f"\nMachine: {machine_line(result['machine'])}")
    write_json(args.json_out, result)
    write_text(args.md_out, markdown(result))
    print(f"Wrote {args.json_out} and {args.md_out}")
    if failed:
        print(f"error: {len(failed)} run(s) failed: {failed[0]['error']}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
