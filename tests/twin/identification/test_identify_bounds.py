"""Fit bounds from the parameters' declared physical ranges, and the flag of a value at its bound.

The bounds of ``identify dynamics`` are each key's declared fit range
(``pam_axis.fields.FieldSpec.fit_range``, documented in docs/parameters.md), not a multiple of the start
value: a rig with 50 N of carriage Coulomb friction and a 40 kg carriage (beyond 4x the default 10 N, and 2.2x
the default 18 kg) is identified from the default start. A value within 1 % of its range's width of a bound is
flagged in report.md and on the command's last line.
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest

from pam_axis.fields import FieldSpec, declare, field_spec
from pam_axis.scenarios.cli import main as cli
from pam_axis.twin.identification.dynamics import DEFAULT_FIT, at_bounds, fit_parameters
from pam_axis.twin.param_files import (
    apply_tables,
    dump_parameters,
    field_meta,
    get_value,
    numeric_keys,
    read_tables,
)
from pam_axis.twin.params import Friction, PlantParameters
from pam_axis.validation import Bounds

DOC = Path(__file__).resolve().parents[3] / "docs" / "parameters.md"


def test_bounds_are_the_declared_fit_ranges_whatever_the_start() -> None:
    low = apply_tables(
        PlantParameters(), {"friction": {"carriage_coulomb": 2.0}, "mechanics": {"carriage_mass": 5.0}}
    )
    high = apply_tables(
        PlantParameters(), {"friction": {"carriage_coulomb": 90.0}, "mechanics": {"carriage_mass": 60.0}}
    )
    for base in (PlantParameters(), low, high):
        for p in fit_parameters(base, DEFAULT_FIT):
            assert (p.lower, p.upper) == field_meta(p.path).fit_range, p.path
            assert p.lower <= p.start <= p.upper
    coulomb = {p.path: p for p in fit_parameters(PlantParameters(), DEFAULT_FIT)}["friction.carriage_coulomb"]
    assert coulomb.upper >= 5 * 50.0  # a rig with 50 N is well inside, from a 10 N start


def test_a_start_outside_the_fit_range_widens_it() -> None:
    base = apply_tables(PlantParameters(), {"friction": {"carriage_coulomb": 450.0}})
    (p,) = fit_parameters(base, ["friction.carriage_coulomb"])
    assert (p.lower, p.upper) == (0.0, 450.0)


def test_every_fit_range_lies_inside_the_accepted_range_and_is_documented() -> None:
    text = DOC.read_text()
    section = text.split("## Fit ranges", 1)[1].split("\n## ", 1)[0]
    declared = [k for k in numeric_keys() if field_meta(k).fit_range is not None]
    assert set(DEFAULT_FIT) <= set(declared)
    assert sorted(re.findall(r"^\| `([\w.]+)` \|", section, flags=re.M)) == sorted(declared)
    for path in declared:
        spec = field_meta(path)
        lo, hi = spec.fit_range
        assert spec.bounds.contains(lo) and spec.bounds.contains(hi), path
        assert spec.fit_source, path
        row = re.search(rf"^\| `{re.escape(path)}` \| ([^|]+) \| ([^|]+) \|", section, flags=re.M)
        assert row, f"docs/parameters.md, fit ranges: no row for {path}"
        assert [float(row.group(1)), float(row.group(2))] == [lo, hi], path


def test_a_fit_range_outside_the_accepted_range_or_without_source_is_refused() -> None:
    with pytest.raises(ValueError, match="not a range inside"):
        FieldSpec("float", Bounds(0.0, 1.0), fit_range=(0.5, 2.0), fit_source="x")
    with pytest.raises(ValueError, match="without its source"):
        FieldSpec("float", Bounds(0.0, 1.0), fit_range=(0.1, 0.5))
    f = declare(1.0, "float", Bounds(0.0, 10.0), fit_range=(0.5, 2.0), fit_source="data")
    assert field_spec(f.metadata).search_range == (0.5, 2.0)
    spec = field_spec(next(f for f in dataclasses.fields(Friction) if f.name == "pivot_smoothing"))
    assert spec.search_range == (0.0, 1.0)  # no fit range: the accepted one


def test_a_value_within_one_percent_of_its_bound_is_flagged() -> None:
    params = fit_parameters(PlantParameters(), ["friction.pivot_coulomb", "mechanics.carriage_mass"])
    span_pivot = params[0].upper - params[0].lower
    flags = at_bounds(params, np.array([params[0].upper - 0.009 * span_pivot, 30.0]))
    assert len(flags) == 1 and flags[0].startswith("friction.pivot_coulomb = ")
    assert "upper bound 5" in flags[0]
    assert at_bounds(params, np.array([params[0].upper - 0.011 * span_pivot, 30.0])) == []
    low = at_bounds(params, np.array([0.1, params[1].lower + 0.5]))
    assert len(low) == 1 and "carriage_mass" in low[0] and "lower bound 2" in low[0]


# ----------------------------------------------------------------------------------------------------------
# The 50 N / 40 kg rig, identified from the default start
# ----------------------------------------------------------------------------------------------------------

HEAVY = {"friction": {"carriage_coulomb": 50.0}, "mechanics": {"carriage_mass": 40.0}}
#: Within this fraction of the truth from the default start (a twin rig: the structure is the twin's).
HEAVY_TOLERANCE = {"friction.carriage_coulomb": 0.05, "mechanics.carriage_mass": 0.03}


@pytest.fixture(scope="module")
def heavy_rig(tmp_path_factory) -> dict:
    root = tmp_path_factory.mktemp("heavy")
    rig = root / "rig.toml"
    rig.write_text(
        dump_parameters(
            apply_tables(PlantParameters(), HEAVY),
            keys=["friction.carriage_coulomb", "mechanics.carriage_mass"],
        )
    )
    rec = root / "rec.csv"
    argv = ["run", "identification", "--plant", str(rig), "--recording", str(rec), "--duration-s", "6"]
    assert cli.main([*argv, "--out", str(root / "run")]) == 0
    return {"root": root, "rig": rig, "rec": rec}


def _last_line(capsys) -> str:
    return capsys.readouterr().out.strip().splitlines()[-1]


@pytest.mark.slow
def test_heavy_rig_identified_from_the_default_start(heavy_rig: dict, capsys) -> None:
    out = heavy_rig["root"] / "ident"
    # the default fit set but the pivot friction (0.1 N m: 6 s of recording do not resolve it next to 50 N at
    # the carriage; it ends at its lower bound 0 and is flagged), windows 0.2 s every 0.4 s
    fit = ",".join(p for p in DEFAULT_FIT if p != "friction.pivot_coulomb")
    argv = ["identify", "dynamics", str(heavy_rig["rec"]), "--fit", fit, "--workers", "2"]
    assert cli.main([*argv, "--stride-s", "0.4", "--max-evaluations", "10", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    found = {f"{t}.{k}": v for t, e in read_tables(out / "identified.toml").items() for k, v in e.items()}
    truth = apply_tables(PlantParameters(), HEAVY)
    rows = {p: (found[p], get_value(truth, p)) for p in found}
    print(printed, rows)
    last = printed.strip().splitlines()[-1]
    assert last.startswith("results: "), last  # no value at a bound
    for path, tol in HEAVY_TOLERANCE.items():
        value, true = rows[path]
        assert abs(value / true - 1.0) <= tol, rows
    report = (out / "report.md").read_text()
    assert "| friction.carriage_coulomb | 10 |" in report and "| [0, 300] | N |" in report
    assert "**At a bound**" not in report


@pytest.mark.slow
def test_a_value_at_its_bound_is_flagged_in_the_report_and_the_last_line(heavy_rig: dict, capsys) -> None:
    # the pivot friction alone stands in for the 40 N of carriage friction the default start lacks: it runs
    # into its upper bound (5 N m, 6.7 N at the carriage)
    out = heavy_rig["root"] / "pivot"
    argv = [
        "identify",
        "dynamics",
        str(heavy_rig["rec"]),
        "--fit",
        "friction.pivot_coulomb",
        "--out",
        str(out),
    ]
    assert cli.main([*argv, "--max-evaluations", "12"]) == 0
    last = _last_line(capsys)
    assert last.startswith("at a bound (1): friction.pivot_coulomb = "), last
    assert "upper bound 5 (fit range [0, 5] N m)" in last
    report = (out / "report.md").read_text()
    assert "**At a bound** (within 1 % of the fit range's width):" in report
    assert "- friction.pivot_coulomb = " in report.split("**At a bound**", 1)[1]


@pytest.mark.slow
def test_a_weighed_carriage_given_by_fix_separates_the_force_scale(heavy_rig: dict, capsys) -> None:
    # the bench way to separate carriage mass and force scale: the weighed mass in the --plant file, held by
    # --fix; the force scale starts 10 % off and must come out by itself
    out = heavy_rig["root"] / "weighed"
    plant = heavy_rig["root"] / "weighed.toml"
    plant.write_text("[mechanics]\ncarriage_mass = 40.0\n\n[muscle]\nforce_scale = 1.1\n")
    fit = "muscle.force_scale,friction.carriage_coulomb,friction.carriage_viscous"
    argv = ["identify", "dynamics", str(heavy_rig["rec"]), "--fit", f"{fit},mechanics.carriage_mass"]
    argv += ["--plant", str(plant), "--fix", "mechanics.carriage_mass", "--workers", "2", "--stride-s", "0.4"]
    assert cli.main([*argv, "--max-evaluations", "6", "--out", str(out)]) == 2  # fitted and given: refused
    assert "also named in --fit" in capsys.readouterr().err and not out.exists()
    argv[4] = fit
    assert cli.main([*argv, "--max-evaluations", "6", "--out", str(out)]) == 0
    found = read_tables(out / "identified.toml")
    assert found["mechanics"]["carriage_mass"] == 40.0
    assert abs(found["muscle"]["force_scale"] - 1.0) <= 0.02, found
    text = (out / "identified.toml").read_text()
    assert re.search(r"carriage_mass = 40\.0 +# kg; given \(--fix\), not fitted", text), text
    report = (out / "report.md").read_text()
    assert "**Given, not fitted**" in report and "- mechanics.carriage_mass = 40 kg" in report
    assert "force scale per carriage mass" not in report  # the mass is not fitted: no ratio to report
