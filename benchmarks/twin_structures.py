"""Cost of the twin's optional structures with the native callbacks: one 2 ms period per structure.

Run from the repository root::

    python -m benchmarks.twin_structures            # full
    python -m benchmarks.twin_structures --quick    # tiny configuration (keeps the script from rotting)

``Twin.step`` (one control period: ``mj_step(nstep=substeps)``, the state refresh and the checks) with the
native callbacks, for the default structures and for each option of ``docs/parameters.md``: the Dahl
hysteresis, the first-order spool, a venting path with its own C and b, the Stribeck guideway friction, and
all four at once. The cases are interleaved over ``--repeats`` rounds (median of the rounds); each round
resets the twin and drives it open loop by the slow voltage wave of :mod:`benchmarks.twin_step`.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys

import numpy as np

from benchmarks.common import add_output_args, fmt, machine_info, report
from benchmarks.twin_step import time_period
from pam_axis.twin.params import PlantParameters
from pam_axis.twin.plant import Twin


def _with(**tables: dict) -> PlantParameters:
    """Return the nominal plant with some fields of some tables replaced."""
    p = PlantParameters()
    return dataclasses.replace(
        p, **{t: dataclasses.replace(getattr(p, t), **fields) for t, fields in tables.items()}
    )


#: The structures measured: label -> the parameter tables it changes.
CASES: dict[str, dict[str, dict]] = {
    "default (rate hysteresis, second-order spool)": {},
    'muscle.hysteresis_model = "dahl"': {"muscle": {"hysteresis_model": "dahl"}},
    'valve.spool_model = "first_order"': {"valve": {"spool_model": "first_order"}},
    "valve.vent_sonic_conductance, vent_critical_ratio": {
        "valve": {"vent_sonic_conductance": 2.2e-8, "vent_critical_ratio": 0.4}
    },
    "friction.carriage_stribeck = 10 N": {"friction": {"carriage_stribeck": 10.0}},
    "all four": {
        "muscle": {"hysteresis_model": "dahl"},
        "valve": {"spool_model": "first_order", "vent_sonic_conductance": 2.2e-8, "vent_critical_ratio": 0.4},
        "friction": {"carriage_stribeck": 10.0},
    },
}


def measure(repeats: int, periods: int) -> dict:
    """Interleaved medians of ``Twin.step`` (native callbacks) per structure, s."""
    twins = {label: Twin(_with(**tables), seed=0, physics="native") for label, tables in CASES.items()}
    p_l, p_r = next(iter(twins.values())).equilibrium_pressures(0.0, 4e5)
    for twin in twins.values():
        with twin:  # warm-up: first calls, caches, compiled callbacks
            twin.reset(0.0, p_l, p_r)
            time_period(twin, 20)
    times: dict[str, list[float]] = {label: [] for label in CASES}
    for _ in range(repeats):
        for label, twin in twins.items():
            with twin:
                twin.reset(0.0, p_l, p_r)
                times[label].append(time_period(twin, periods))
    medians = {label: float(np.median(t)) for label, t in times.items()}
    base = medians[next(iter(CASES))]
    return {
        "repeats": repeats,
        "periods": periods,
        "load_average_1min": os.getloadavg()[0],
        "cases": [
            {"structure": label, "period_native_median_s": t, "ratio_to_default": t / base}
            for label, t in medians.items()
        ],
    }


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark, print the table, write JSON and markdown."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny configuration")
    parser.add_argument("--repeats", type=int, default=7, help="interleaved rounds (default 7)")
    add_output_args(parser, "twin_structures")
    args = parser.parse_args(argv)
    repeats, periods = (2, 50) if args.quick else (args.repeats, 1000)
    if repeats < 1:
        parser.error("--repeats must be >= 1")
    res = measure(repeats, periods)
    info = machine_info()
    headers = ["structure", "Twin.step, native [us]", "against the default"]
    rows = [
        [c["structure"], fmt(c["period_native_median_s"] * 1e6, ".1f"), fmt(c["ratio_to_default"], ".2f")]
        for c in res["cases"]
    ]
    worst = max(c["ratio_to_default"] for c in res["cases"])
    notes = (
        f"one 2 ms period (4 plant steps) with the native callbacks, median of {res['repeats']} interleaved "
        f"rounds of {res['periods']} periods; the slowest structure takes {worst:.2f}x the default's time. "
        f"1-min load average during the run: {res['load_average_1min']:.1f} on {info['nproc']} CPUs."
    )
    report(args, info, headers, rows, notes, res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
