"""Batched open-loop rollouts (:func:`pam_axis.twin.rollout.rollout`): throughput on 1 and 2 threads.

Run from the repository root::

    python -m benchmarks.rollout_scaling            # 16 trajectories x 1 s, 21 interleaved repeats
    python -m benchmarks.rollout_scaling --quick    # tiny configuration

What is measured: the twin (native callbacks) driven open loop by random valve-voltage sequences from one
state at rest, ``--trajectories`` trajectories of ``--periods`` 2 ms control periods, in one
``rollout(..., nthread=N)`` call for N = 1 and 2, and the same work done by sequential ``Twin.step`` calls in
Python, for reference. Throughput = simulated control periods per second of wall time; the cases alternate
over the repeats, medians. Target: 2 threads >= 1.6x one. A rollout of this size takes about 0.1 s, so a
moment's load from elsewhere on a shared machine moves single repeats by tens of percent: the ratio is that
of the medians over many rounds, and the spread of the per-round ratios is reported beside it.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Sequence

import numpy as np

from benchmarks.common import (
    add_output_args,
    fmt,
    machine_info,
    report,
)
from pam_axis.twin.plant import Twin
from pam_axis.twin.rollout import rollout

#: Throughput of 2 threads over 1 that the rollouts must reach.
TARGET_SPEEDUP = 1.6


def _voltages(trajectories: int, periods: int) -> np.ndarray:
    """Random held voltages around the closed valve, new every 20 ms (seeded)."""
    rng = np.random.default_rng(0)
    steps = rng.normal(0.0, 0.4, (trajectories, (periods + 9) // 10, 2))
    return 5.0 + np.repeat(steps, 10, axis=1)[:, :periods]


def measure(trajectories: int, periods: int, repeats: int) -> dict:
    """Interleaved medians of the wall time of each case."""
    twin = Twin()
    twin.reset(0.0, 4e5, 4e5)
    x0 = twin.physics_state()
    v = _voltages(trajectories, periods)
    rollout(twin, x0, v[:, :5], nthread=2)  # warm-up
    times: dict[str, list[float]] = {"1 thread": [], "2 threads": [], "Twin.step loop": []}
    for _ in range(repeats):
        for n in (1, 2):
            t0 = time.perf_counter()
            out = rollout(twin, x0, v, nthread=n)
            times[f"{n} thread{'s' if n > 1 else ''}"].append(time.perf_counter() - t0)
            assert out.finite.all()
        seq = Twin()
        t0 = time.perf_counter()
        with seq:
            for i in range(min(trajectories, 4)):  # a quarter of the work at most: it is the slow case
                seq.set_physics_state(x0)
                for k in range(periods):
                    seq.step(v[i, k])
        times["Twin.step loop"].append((time.perf_counter() - t0) * trajectories / min(trajectories, 4))
    work = trajectories * periods
    res = {
        "trajectories": trajectories,
        "periods": periods,
        "repeats": repeats,
        "load_average_1min": os.getloadavg()[0],
        "cases": {
            k: {"wall_median_s": float(np.median(t)), "periods_per_s": work / float(np.median(t))}
            for k, t in times.items()
        },
    }
    res["speedup_2_over_1"] = (
        res["cases"]["1 thread"]["wall_median_s"] / res["cases"]["2 threads"]["wall_median_s"]
    )
    per_round = np.array(times["1 thread"]) / np.array(times["2 threads"])
    res["speedup_per_round_quartiles"] = [float(q) for q in np.percentile(per_round, [25, 50, 75])]
    return res


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark, print the table, write JSON and markdown."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny configuration")
    parser.add_argument("--trajectories", type=int, default=16, help="trajectories per rollout (default 16)")
    parser.add_argument("--periods", type=int, default=500, help="2 ms periods per trajectory (default 500)")
    parser.add_argument("--repeats", type=int, default=21, help="interleaved rounds (default 21)")
    add_output_args(parser, "rollout_scaling")
    args = parser.parse_args(argv)
    trajectories, periods, repeats = (
        (4, 50, 1) if args.quick else (args.trajectories, args.periods, args.repeats)
    )
    if min(trajectories, periods, repeats) < 1:
        parser.error("--trajectories, --periods and --repeats must be >= 1")
    res = measure(trajectories, periods, repeats)
    info = machine_info()
    headers = ["case", "wall time median [s]", "control periods / s"]
    rows = [
        [k, fmt(c["wall_median_s"], ".3f"), fmt(c["periods_per_s"], ".0f")] for k, c in res["cases"].items()
    ]
    note = (
        f"{trajectories} trajectories x {periods} periods (2 ms) per rollout; 2 threads / 1 thread = "
        f"{res['speedup_2_over_1']:.2f}x (target >= {TARGET_SPEEDUP:g}x: "
        f"{'met' if res['speedup_2_over_1'] >= TARGET_SPEEDUP else 'NOT met'}); per round (1 thread, then 2, "
        f"back to back) quartiles {' / '.join(f'{q:.2f}' for q in res['speedup_per_round_quartiles'])}x over "
        f"{repeats} rounds. 1-min load average {res['load_average_1min']:.1f} on {info['nproc']} CPUs."
    )
    report(args, info, headers, rows, note, res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
