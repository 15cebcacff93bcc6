"""Wall time of ``identify dynamics``: 7 and 12 parameters from 30 s of recording, 2 workers.

Run from the repository root::

    python -m benchmarks.identify          # the identification scenario (30 s) recorded on a perturbed rig
    python -m benchmarks.identify --quick  # 0.6 s of it, 1 parameter, 2 evaluations (keeps the script alive)
    python -m benchmarks.identify --larger-only --json-out benchmarks/results/identify_larger.json \
        --md-out benchmarks/results/identify_larger.md    # the larger fit alone

The recording is made first (not timed): the built-in ``identification`` scenario, closed loop, on the twin
with the example rig's parameter file, ``examples/rig/rig.toml`` (n = 1.20, conductance -12 %, b = 0.36,
friction x2, carriage 24 kg, force scale 0.95) and sensor noise. Then
:func:`pam_axis.twin.identification.dynamics.identify_dynamics` fits the default fit set without the pivot
friction (7 parameters) from the defaults, once on the local process pool and once on a Dask LocalCluster,
2 workers each. Then the larger fit of ``--structure muscle.hysteresis_model=dahl,valve.spool_model=
first_order`` (:data:`STRUCTURE`): the whole default fit set and the keys the structure adds (hysteresis size
and length, spool time constant, leakage), on the local pool - one candidate of ``--structure auto``, which
fits four. Wall time includes starting the engine. Goal: <= 2 min on 2 cores. The 1-minute load average is
recorded with each case: the machine is shared.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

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
from pam_axis.scenarios.closed_loop.runner import prepare, run_prepared
from pam_axis.scenarios.engines import open_executor
from pam_axis.scenarios.schema.scenario import ParameterFiles, load_builtin
from pam_axis.twin.identification.dynamics import DEFAULT_FIT, DynamicsSettings, identify_dynamics
from pam_axis.twin.identification.structure import structure_keys, with_structure
from pam_axis.twin.param_files import get_value, load_parameter_file
from pam_axis.twin.params import PlantParameters
from pam_axis.twin.recording import read_recording, recording_columns, recording_to_csv

#: The example rig (its parameter file is the truth the fit is checked against).
RIG_FILE = Path(__file__).resolve().parents[1] / "examples" / "rig" / "rig.toml"
FIT = tuple(p for p in DEFAULT_FIT if p != "friction.pivot_coulomb")
#: The structure of the larger fit.
STRUCTURE = {"muscle.hysteresis_model": "dahl", "valve.spool_model": "first_order"}
#: (engine, workers, structure or None).
CASES = (("local", 2, None), ("dask", 2, None), ("local", 2, STRUCTURE))


def record(folder: Path, duration_s: float | None) -> tuple[Path, Path]:
    """Record the identification scenario on the example rig; returns its parameter file and the recording."""
    rig = RIG_FILE
    scenario = load_builtin("identification", ParameterFiles(plant=str(rig)))
    if duration_s is not None:
        scenario = scenario.with_overrides(duration_s=duration_s)
    result = run_prepared(prepare(scenario))
    rec = folder / "rec.csv"
    rec.write_text(recording_to_csv(recording_columns(result.series)))
    return rig, rec


def measure(quick: bool, larger_only: bool = False) -> dict:
    """Wall time of every case of :data:`CASES` (``larger_only``: of the structure's alone)."""
    paths = FIT[1:2] if quick else FIT
    settings = DynamicsSettings(max_evaluations=2) if quick else DynamicsSettings()
    with tempfile.TemporaryDirectory() as tmp:
        rig, rec_path = record(Path(tmp), 0.6 if quick else None)
        truth = load_parameter_file(rig)
        rec = read_recording(rec_path)
        runs = []
        for engine, workers, structure in CASES:
            if larger_only and structure is None:
                continue
            base, keys = PlantParameters(), list(paths)
            if structure is not None:
                base = with_structure(base, structure)
                extra = structure_keys(structure, base)
                keys = list(extra[:1]) if quick else [*DEFAULT_FIT, *extra]
            start = time.perf_counter()
            with open_executor(engine, workers) as executor:
                fit = identify_dynamics([rec], base, keys, settings, executor)
            wall = time.perf_counter() - start
            runs.append(
                {
                    "engine": engine,
                    "workers": workers,
                    "fit": "default" if structure is None else "structure " + ", ".join(structure.values()),
                    "parameters": len(keys),
                    "recording_s": rec.duration,
                    "windows": fit.windows,
                    "evaluations": fit.evaluations,
                    "simulated_windows": fit.simulated_windows,
                    "wall_time_s": wall,
                    "windows_per_s": fit.simulated_windows / wall,
                    "load_average_1min": os.getloadavg()[0],
                    "identified": {
                        p.path: {
                            "value": float(x),
                            "standard_error": float(se),
                            "truth": float(get_value(truth, p.path)),
                        }
                        for p, x, se in zip(fit.parameters, fit.value, fit.standard_error, strict=True)
                    },
                }
            )
    return {"runs": runs, "goal_s": 120.0}


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark, print the table, write JSON and markdown."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="0.6 s recording, 1 parameter, 2 evaluations")
    parser.add_argument("--larger-only", action="store_true", help="only the larger fit of a structure")
    add_output_args(parser, "identify")
    args = parser.parse_args(argv)
    res = measure(args.quick, args.larger_only)
    info = machine_info()
    headers = ["engine", "workers", "fit", "parameters", "recording [s]", "evaluations", "windows simulated",
               "wall time [s]", "load avg"]  # fmt: skip
    rows = [
        [r["engine"], str(r["workers"]), r["fit"], str(r["parameters"]), fmt(r["recording_s"], ".1f"),
         str(r["evaluations"]), str(r["simulated_windows"]), fmt(r["wall_time_s"], ".1f"),
         fmt(r["load_average_1min"], ".1f")]
        for r in res["runs"]
    ]  # fmt: skip
    print(text_table(headers, rows))
    first = res["runs"][0]["identified"]
    for path, v in first.items():
        rel = 100.0 * (v["value"] - v["truth"]) / v["truth"]
        print(
            f"{path:<30} {v['value']:.5g} +- {v['standard_error']:.2g} (truth {v['truth']:.5g}, {rel:+.2f} %)"
        )
    print(machine_line(info))
    write_json(args.json_out, {"machine": info, "results": res})
    md = markdown_table(headers, rows)
    md += f"\n\nGoal: <= {res['goal_s']:g} s on 2 cores.\n\n{machine_line(info)}\n"
    write_text(args.md_out, md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
