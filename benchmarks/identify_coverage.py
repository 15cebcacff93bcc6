"""Coverage of the intervals of ``identify dynamics`` on plants that are not the twin; the closed loop.

Run from the repository root::

    python -m benchmarks.identify_coverage           # 4 plants, 20 s of the identification scenario each
    python -m benchmarks.identify_coverage --quick   # 1 plant, 2 s, 1 parameter, 2 evaluations
    python -m benchmarks.identify_coverage --plants 3 --duration-s 10 --structure-auto  # and 4 structures

The plants are the independent simulator of the tests (``tests/helpers/paper_plant.py``: the paper's
equations, its own Runge-Kutta integrator, Dahl hysteresis with memory, a first-order valve lag, its own
leakage, atan friction smoothing), with parameters and structure drawn from a seeded generator
(``paper_plant.plants``).
Each is closed with the project's controller on the ``identification`` scenario and recorded in the
``identify dynamics`` format; the default fit set is identified from the defaults (2 local workers). For every
plant and parameter: the error, the Jacobian's interval, the block sandwich's and the recommended one at 95 %,
and whether the truth lies inside; the coverage over all plants and parameters of each. Then the ``nominal``
scenario on each plant, with the controller's default model and with the identified one: the position metrics.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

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
from pam_axis.scenarios.engines import open_executor
from pam_axis.scenarios.outputs.identification.dynamics_report import identified_toml
from pam_axis.twin.identification.dynamics import DEFAULT_FIT, DynamicsSettings, identify_dynamics
from pam_axis.twin.identification.structure import describe, identify_structure
from pam_axis.twin.param_files import apply_tables, get_value
from pam_axis.twin.params import PlantParameters
from pam_axis.twin.recording import read_recording

# the independent plant lives with the tests (it must share nothing with the twin but parameter values)
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "helpers"))
import paper_plant

POSITION = ("rms_position_error_m", "max_position_error_moving_m", "max_position_error_steady_m")
METHODS = ("white", "block", "recommended")


#: The twin's keys of the plant's own structure: what a structure fit's values are compared with.
STRUCTURE_TRUTH = {
    "muscle.hysteresis": "hysteresis",
    "muscle.hysteresis_length": "hysteresis_length",
    "valve.spool_time_constant": "valve_lag_s",
    "valve.leakage": "leakage",
}


def _rows(fit, params: PlantParameters, structure: paper_plant.Structure) -> list[dict]:
    """One row per compared parameter and per combination of the fit.

    ``counted``: whether the row is one of what the fit reports as identified - a parameter, unless it is a
    member of a combination the data do not separate (then the combination is counted in its place).
    """
    iv = fit.intervals
    assert iv is not None
    z = 1.959963984540054
    apart = {m for c in fit.combinations if not c.separated for m in c.combination.members}
    rows = []
    for i, p in enumerate(fit.parameters):
        if p.path in STRUCTURE_TRUTH:
            truth = getattr(structure, STRUCTURE_TRUTH[p.path])
        elif p.path.startswith(("muscle.hysteresis", "valve.spool", "friction.carriage_smoothing")):
            # no counterpart in the plant (the rate model's speed, a second-order spool; the plant smooths
            # its friction by atan, the twin by tanh: their speeds are not the same number)
            continue
        else:
            truth = get_value(params, p.path)
        if isinstance(truth, str) or truth is None:
            continue
        truth = float(truth)
        x = float(fit.value[i])
        se = {"white": iv.white[i], "block": iv.block[i], "recommended": iv.recommended[i]}
        if iv.within is not None:  # --structure auto: the chosen structure's own, before the averaging
            se["chosen alone"] = iv.within[i]
        rows.append(
            {
                "path": p.path,
                "kind": "parameter",
                "counted": p.path not in apart,
                "truth": truth,
                "value": x,
                "error_rel": (x - truth) / truth if truth else float("nan"),
                "se": {k: float(v) for k, v in se.items()},
                "inside": {k: bool(abs(x - truth) <= z * v) for k, v in se.items()},
                "halves": [float(iv.halves[0, i]), float(iv.halves[1, i])],
            }
        )
    for c in fit.combinations:
        truth = c.combination.of(params)
        se = {"white": c.white, "block": c.block, "recommended": c.recommended}
        if c.within is not None:
            se["chosen alone"] = c.within
        rows.append(
            {
                "path": c.name,
                "kind": "combination",
                "counted": not c.separated,
                "why": c.why,
                "correlation": c.correlation,
                "truth": truth,
                "value": c.value,
                "error_rel": (c.value - truth) / truth if truth else float("nan"),
                "se": {k: float(v) for k, v in se.items()},
                "inside": {k: bool(abs(c.value - truth) <= z * v) for k, v in se.items()},
                "halves": list(c.halves),
            }
        )
    return rows


def one_plant(
    index: int, plant: tuple, duration_s: float, quick: bool, folder: Path, structure: bool
) -> dict:
    """Record, identify and close the loop on one plant (``structure``: also with auto); returns its rows."""
    params, plant_structure, seed = plant
    t0 = time.perf_counter()
    series = paper_plant.record(params, plant_structure, "identification", duration_s=duration_s, seed=seed)
    rec_path = folder / f"rec{index}.csv"
    rec_path.write_text(paper_plant.recording(series))
    record_s = time.perf_counter() - t0
    paths = DEFAULT_FIT[:1] if quick else DEFAULT_FIT
    settings = DynamicsSettings(max_evaluations=2) if quick else DynamicsSettings()
    with open_executor("local", 2) as executor:
        fit = identify_dynamics([read_recording(rec_path)], PlantParameters(), paths, settings, executor)
    rows = _rows(fit, params, plant_structure)
    model = folder / f"identified{index}.toml"
    model.write_text(identified_toml(fit, [rec_path.name], "benchmark"))
    loops = {}
    loop_s = 0.0 if quick else None
    auto: dict = {}
    if not quick:
        t1 = time.perf_counter()
        models = [("default", None), ("identified", str(model))]
        for label, file in models:
            run = paper_plant.record(params, plant_structure, "nominal", seed=seed + 50, model_file=file)
            if file is None:  # the default model's run is the held-out recording of --structure auto
                held = folder / f"held{index}.csv"
                held.write_text(paper_plant.recording(run))
            m = paper_plant.metrics(run)
            loops[label] = {k: float(m[k]) for k in POSITION}
            if label == "identified" and structure:
                choice = auto_fit(rec_path, held, folder, index, paths, settings)
                auto = _auto(choice, params, plant_structure)
                run = paper_plant.record(params, plant_structure, "nominal", seed=seed + 50,
                                         model_file=str(folder / f"auto{index}.toml"))  # fmt: skip
                m = paper_plant.metrics(run)
                loops["identified, --structure auto"] = {k: float(m[k]) for k in POSITION}
                given = mass_given_fit(choice, rec_path, folder, index, params, settings)
                auto["mass_given"] = {
                    "rows": _rows(given, params, plant_structure),
                    "fit_wall_time_s": given.wall_time_s,
                    "evaluations": given.evaluations,
                }
                run = paper_plant.record(params, plant_structure, "nominal", seed=seed + 50,
                                         model_file=str(folder / f"given{index}.toml"))  # fmt: skip
                m = paper_plant.metrics(run)
                loops["identified, auto, carriage mass given"] = {k: float(m[k]) for k in POSITION}
        loop_s = time.perf_counter() - t1
    elif structure:  # the recording as its own held-out one: the script's path, not a result
        auto = _auto(auto_fit(rec_path, rec_path, folder, index, paths, settings), params, plant_structure)
    return {
        "plant": index,
        "structure": plant_structure.__dict__,
        "parameters": rows,
        "closed_loop": loops,
        "structure_auto": auto,
        "fit_wall_time_s": fit.wall_time_s,
        "evaluations": fit.evaluations,
        "windows": fit.windows,
        "record_wall_time_s": record_s,
        "closed_loop_wall_time_s": loop_s,
        "load_average_1min": os.getloadavg()[0],
    }


def auto_fit(
    rec_path: Path, held: Path, folder: Path, index: int, paths: tuple[str, ...], settings: DynamicsSettings
):
    """``--structure auto`` on the plant's recording with its held-out one; writes ``auto<index>.toml``."""
    with open_executor("local", 2) as executor:
        choice = identify_structure(
            [read_recording(rec_path)], PlantParameters(), paths, read_recording(held), settings, executor
        )
    best = choice.best
    text = identified_toml(best.fit, [rec_path.name], "benchmark", best.structure)
    (folder / f"auto{index}.toml").write_text(text)
    return choice


#: The key a bench measures apart from the recordings: the weighed carriage (``--fix``).
GIVEN = "mechanics.carriage_mass"


def mass_given_fit(choice, rec_path: Path, folder: Path, index: int, params: PlantParameters, settings):
    """Refit the chosen structure with the carriage mass given (weighed: the plant's); ``given<i>.toml``.

    What ``identify dynamics --structure <the chosen one> --fix mechanics.carriage_mass`` does with the mass
    in the ``--plant`` file; it starts from the structure fit's values.
    """
    best = choice.best
    base = apply_tables(best.fit.plant, {"mechanics": {"carriage_mass": params.mechanics.carriage_mass}})
    keys = [p for p in best.fit.paths if p != GIVEN]
    with open_executor("local", 2) as executor:
        fit = identify_dynamics([read_recording(rec_path)], base, keys, settings, executor)
    text = identified_toml(fit, [rec_path.name], "benchmark", best.structure, [GIVEN])
    (folder / f"given{index}.toml").write_text(text)
    return fit


def _auto(choice, params: PlantParameters, plant_structure: paper_plant.Structure) -> dict:
    """Return the rows, the reason, the weights and the wall time of a structure choice."""
    return {
        "rows": _rows(choice.best.fit, params, plant_structure),
        "reason": choice.reason,
        "weights": {describe(c.structure): w for c, w in zip(choice.candidates, choice.weights, strict=True)},
        "inflation": choice.inflation,
        "fit_wall_time_s": sum(c.fit.wall_time_s for c in choice.candidates),
    }


def _coverage(rows: list[dict], methods: tuple[str, ...], prefix: str = "") -> dict[str, float]:
    """Return each method's coverage over the counted rows and over every parameter row (``... all``)."""
    counted = [r for r in rows if r["counted"]]
    params = [r for r in rows if r["kind"] == "parameter"]
    out = {f"{prefix}{m}": float(np.mean([r["inside"][m] for r in counted])) for m in methods}
    out |= {f"{prefix}{m} all": float(np.mean([r["inside"][m] for r in params])) for m in methods}
    return out


def per_kind(rows: list[dict], method: str) -> dict[str, str]:
    """Inside / cases of each parameter and combination over the plants (``counted`` rows only)."""
    out: dict[str, list[int]] = {}
    for r in rows:
        if r["counted"]:
            hit = out.setdefault(r["path"], [0, 0])
            hit[0] += r["inside"][method]
            hit[1] += 1
    return {k: f"{a}/{b}" for k, (a, b) in out.items()}


def measure(
    quick: bool, count: int, duration_s: float, structure: bool = False, keep: Path | None = None
) -> dict:
    """Every plant of :func:`paper_plant.plants`, and the coverage over all of them."""
    plants = paper_plant.plants(count)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) if keep is None else keep
        folder.mkdir(parents=True, exist_ok=True)
        runs = [one_plant(i, plant, duration_s, quick, folder, structure) for i, plant in enumerate(plants)]
    every = [r for run in runs for r in run["parameters"]]
    coverage = _coverage(every, METHODS)
    kinds = {"default": per_kind(every, "recommended")}
    auto = [r for run in runs for r in run["structure_auto"].get("rows", [])]
    if auto:
        coverage |= _coverage(auto, (*METHODS, "chosen alone"), "auto ")
        kinds["auto"] = per_kind(auto, "recommended")
    given = [r for run in runs for r in run["structure_auto"].get("mass_given", {}).get("rows", [])]
    if given:
        coverage |= _coverage(given, METHODS, "mass given ")
        kinds["mass given"] = per_kind(given, "recommended")
    return {
        "runs": runs,
        "coverage": coverage,
        "per_kind": kinds,
        "level": 0.95,
        "cases": sum(r["counted"] for r in every),
        "duration_s": duration_s,
    }


def _counted(r: dict) -> str:
    if r["kind"] == "combination":
        return "yes (in place of its members)" if r["counted"] else "no (members separated)"
    return "yes" if r["counted"] else "no (in a combination)"


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark, print the tables, write JSON and markdown."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="1 plant, 2 s, 1 parameter, 2 evaluations")
    parser.add_argument("--plants", type=int, default=4, help="how many plants (4)")
    parser.add_argument("--duration-s", type=float, default=20.0, help="recording per plant, s (20)")
    parser.add_argument(
        "--structure-auto",
        action="store_true",
        help="also identify with --structure auto (4 fits a plant), then the chosen structure with the "
        "carriage mass given",
    )
    parser.add_argument("--keep", type=Path, metavar="DIR", help="keep the recordings and models in DIR")
    add_output_args(parser, "identify_coverage")
    args = parser.parse_args(argv)
    res = measure(
        args.quick,
        1 if args.quick else args.plants,
        2.0 if args.quick else args.duration_s,
        args.structure_auto,
        args.keep,
    )
    headers = ["plant", "parameter", "truth", "identified", "error [%]", "se Jacobian", "se block",
               "se recommended", "inside (J / block / rec.)", "counted"]  # fmt: skip
    rows = []
    for run in res["runs"]:
        for r in run["parameters"]:
            inside = " / ".join("yes" if r["inside"][m] else "no" for m in METHODS)
            rows.append([str(run["plant"]), r["path"], fmt(r["truth"], ".4g"), fmt(r["value"], ".4g"),
                         fmt(100 * r["error_rel"], "+.2f"), fmt(r["se"]["white"], ".2g"),
                         fmt(r["se"]["block"], ".2g"), fmt(r["se"]["recommended"], ".2g"),
                         inside, _counted(r)])  # fmt: skip
    cov = res["coverage"]

    def coverage_line(label: str, prefix: str, methods: tuple[str, ...], cases: int) -> str:
        return (
            f"{label}, coverage at 95 % over {cases} cases of what is reported as identified: "
            + ", ".join(f"{m} {100 * cov[prefix + m]:.0f} %" for m in methods)
            + " (over every parameter, combinations not counted: recommended "
            + f"{100 * cov[prefix + 'recommended all']:.0f} %)"
        )

    line = coverage_line("default structure", "", METHODS, res["cases"])
    kinds = "\n".join(
        f"recommended interval, inside / cases by parameter ({label}): "
        + ", ".join(f"{k} {v}" for k, v in kind.items())
        for label, kind in res["per_kind"].items()
    )
    auto_headers = ["plant", "parameter", "truth", "identified", "error [%]", "se chosen alone",
                    "se averaged", "inside (chosen alone / averaged)", "counted"]  # fmt: skip

    def auto_table(key: str) -> list[list[str]]:
        out = []
        for run in res["runs"]:
            part = run["structure_auto"]
            part = part.get("mass_given", {}) if key == "mass_given" else part
            for r in part.get("rows", []):
                alone = r["se"].get("chosen alone", r["se"]["recommended"])
                out.append([str(run["plant"]), r["path"], fmt(r["truth"], ".4g"), fmt(r["value"], ".4g"),
                            fmt(100 * r["error_rel"], "+.2f"), fmt(alone, ".2g"),
                            fmt(r["se"]["recommended"], ".2g"),
                            " / ".join("yes" if abs(r["value"] - r["truth"]) <= 1.959963984540054 * v
                                       else "no" for v in (alone, r["se"]["recommended"])),
                            _counted(r)])  # fmt: skip
        return out

    auto_rows, given_rows = auto_table("rows"), auto_table("mass_given")
    reasons = [
        f"plant {run['plant']}: {run['structure_auto']['reason']}. Weights of the averaged intervals "
        f"(variance inflation c = {run['structure_auto']['inflation']:.3g}): "
        + ", ".join(f"{k} {w:.3g}" for k, w in run["structure_auto"]["weights"].items())
        for run in res["runs"]
        if run["structure_auto"]
    ]
    loop_headers = ["plant", "model", "rms [mm]", "max moving [mm]", "max steady [mm]"]
    loop_rows = [
        [str(run["plant"]), label] + [fmt(1e3 * m[k], ".3f") for k in POSITION]
        for run in res["runs"]
        for label, m in run["closed_loop"].items()
    ]
    timing = "; ".join(
        f"plant {r['plant']}: record {r['record_wall_time_s']:.0f} s, fit {r['fit_wall_time_s']:.0f} s "
        f"({r['evaluations']} evaluations of {r['windows']} windows)"
        + (f", auto {r['structure_auto']['fit_wall_time_s']:.0f} s" if r["structure_auto"] else "")
        + (
            f", mass given {r['structure_auto']['mass_given']['fit_wall_time_s']:.0f} s"
            if r["structure_auto"].get("mass_given")
            else ""
        )
        + f", load {r['load_average_1min']:.1f}"
        for r in res["runs"]
    )
    info = machine_info()
    print(text_table(headers, rows))
    print(line)
    auto_line = given_line = ""
    if auto_rows:
        n_auto = sum(r["counted"] for run in res["runs"] for r in run["structure_auto"]["rows"])
        auto_line = coverage_line("--structure auto", "auto ", (*METHODS, "chosen alone"), n_auto)
        auto_line += " (recommended: averaged over the structures)"
        print(text_table(auto_headers, auto_rows))
        print(auto_line)
        print("\n".join(reasons))
    if given_rows:
        n_given = sum(
            r["counted"] for run in res["runs"] for r in run["structure_auto"]["mass_given"]["rows"]
        )
        given_line = coverage_line("chosen structure, carriage mass given", "mass given ", METHODS, n_given)
        print(text_table(auto_headers, given_rows))
        print(given_line)
    print(kinds)
    if loop_rows:
        print(text_table(loop_headers, loop_rows))
    print(timing)
    print(machine_line(info))
    write_json(args.json_out, {"machine": info, "results": res})
    setup = (
        f"Measured by `python -m benchmarks.identify_coverage` on {len(res['runs'])} plant(s), "
        f"{res['duration_s']:g} s of the identification scenario each, the "
        "default fit set from the defaults"
    )
    md = f"{setup}.\n\n" + markdown_table(headers, rows) + f"\n\n{line}\n"
    if auto_rows:
        md += "\nWith --structure auto:\n\n" + markdown_table(auto_headers, auto_rows)
        md += f"\n\n{auto_line}\n\n"
        md += "\n".join(f"- {r}" for r in reasons) + "\n"
    if given_rows:
        md += (
            "\nThe chosen structure refitted with the carriage mass given (the plant's, as weighed; "
            "`--fix mechanics.carriage_mass`), from the structure fit's values:\n\n"
        )
        md += markdown_table(auto_headers, given_rows) + f"\n\n{given_line}\n"
    md += "\n" + "\n\n".join(kinds.splitlines()) + "\n"
    if loop_rows:
        md += "\nThe nominal scenario on each plant, true carriage position:\n\n"
        md += markdown_table(loop_headers, loop_rows) + "\n"
    md += f"\n{timing}\n\n{machine_line(info)}\n"
    write_text(args.md_out, md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
