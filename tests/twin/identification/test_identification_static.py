"""Static identification: the fits of eq. (7), eq. (5) and the ISO 6358 valve model against known truths.

Synthetic bench files come from tests/helpers/paper_bench.py (fit B of the parameter set with 5 N noise, the
parameter set's volume characteristic, a valve with C = 2.4e-8, b = 0.35), which writes the paper's equations
out again (tests/helpers/paper_model.py) instead of calling the product's formulas: a wrong formula in the
product fits these data badly instead of agreeing with itself. The flow bench has subsonic filling rows and
venting rows whose downstream (exhaust) port is throttled above the atmosphere. The truths are evaluated with
paper_model too; the fitted values with what the twin uses.
"""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

import numpy as np
import paper_bench
import paper_model
import pytest

from pam_axis.scenarios.outputs.identification.report import format_report
from pam_axis.scenarios.outputs.identification.toml_out import identified_toml
from pam_axis.twin.identification import force, valve, volume
from pam_axis.twin.identification.bench import BenchDataError, read_bench
from pam_axis.twin.param_files import load_parameter_file
from pam_axis.twin.params import ATMOSPHERE_PA, BAR, Muscle, PlantParameters, Supply, Valve
from pam_axis.twin.physics.muscle import force_coefficients, muscle_force
from pam_axis.twin.physics.muscle import volume as twin_volume
from pam_axis.twin.physics.valve import conductances, iso6358_flow

TRUTH_MUSCLE = Muscle.with_force_map("measured")
TRUTH_VALVE = Valve(sonic_conductance=2.4e-8, critical_ratio=0.35)
#: The region the fitted characteristics are held against: 0..25 % contraction, 1..7 bar absolute.
GRID_DL = np.linspace(0.0, 0.25, 51) * Muscle().length
GRID_P = np.linspace(1.0, 7.0, 31) * BAR


@pytest.fixture(scope="module")
def make_bench():
    return paper_bench.make


def _write_csv(path: Path, columns: dict[str, np.ndarray]) -> Path:
    names = list(columns)
    rows = [",".join(names)] + [
        ",".join(repr(float(columns[c][i])) for c in names) for i in range(len(columns[names[0]]))
    ]
    path.write_text("\n".join(rows) + "\n", encoding="utf-8")
    return path


def _forces(muscle: Muscle) -> np.ndarray:
    a, b = force_coefficients(muscle)
    return np.array([[muscle_force(a, b, dl, p)[0] for p in GRID_P] for dl in GRID_DL])


def _paper_forces(muscle: Muscle) -> np.ndarray:
    params = dataclasses.replace(PlantParameters(), muscle=muscle)
    return np.array([[paper_model.force(params, dl, p) for p in GRID_P] for dl in GRID_DL])


def _paper_volumes(muscle: Muscle) -> np.ndarray:
    params = dataclasses.replace(PlantParameters(), muscle=muscle)
    return np.array([[paper_model.volume(params, dl, p) for p in GRID_P] for dl in GRID_DL])


def _volumes(muscle: Muscle) -> np.ndarray:
    return np.array(
        [
            [twin_volume(muscle.volume_a, muscle.volume_b0, muscle.volume_b1, dl, p)[0] for p in GRID_P]
            for dl in GRID_DL
        ]
    )


# --------------------------------------------------------------------------------------------------------
# Force, eq. (7)
# --------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_force_from_fit_b_with_5n_noise_within_1_percent_of_fmax(make_bench, tmp_path, seed):
    make_bench(tmp_path, seed)
    result = force.fit_force(force.read_force_bench(tmp_path / "force.csv"))
    fitted = result.parameters().muscle
    truth, got = _paper_forces(TRUTH_MUSCLE), _forces(fitted)
    f_max = Muscle().max_force
    # What the twin uses (a tendon cannot push: F >= 0) over the whole region ...
    assert np.max(np.abs(np.maximum(got, 0.0) - np.maximum(truth, 0.0))) <= 0.01 * f_max
    # ... and the polynomial itself wherever the true muscle is taut.
    assert np.max(np.abs(got - truth)[truth > 0.0]) <= 0.01 * f_max
    assert 4.0 < result.residual_rms < 6.0  # the 5 N noise, seen through the residuals


def test_force_fit_is_exact_on_noiseless_data(tmp_path):
    kappa, p_g = np.meshgrid(np.linspace(0.0, 0.25, 11), np.arange(1.0, 7.0))
    dl, p = kappa.ravel() * TRUTH_MUSCLE.length, ATMOSPHERE_PA + p_g.ravel() * BAR
    truth = dataclasses.replace(PlantParameters(), muscle=TRUTH_MUSCLE)
    f = np.array([paper_model.force(truth, x, y) for x, y in zip(dl, p, strict=True)])
    path = _write_csv(tmp_path / "f.csv", {"contraction_m": dl, "pressure_pa": p, "force_n": f})
    result = force.fit_force(force.read_force_bench(path))
    np.testing.assert_allclose(result.value("muscle", "force_alpha"), TRUTH_MUSCLE.force_alpha, rtol=1e-7)
    np.testing.assert_allclose(result.value("muscle", "force_beta"), TRUTH_MUSCLE.force_beta, rtol=1e-7)
    assert result.residual_max < 1e-6


def test_force_lower_degrees_fix_the_rest_at_zero(make_bench, tmp_path):
    make_bench(tmp_path, 4)
    result = force.fit_force(force.read_force_bench(tmp_path / "force.csv", degrees=(2, 3)), degrees=(2, 3))
    assert len(result.fitted) == 7
    assert result.value("muscle", "force_alpha")[3] == 0.0
    assert result.value("muscle", "force_beta")[4] == 0.0
    text = identified_toml(result, "2026-01-02")
    assert "alpha_3 fixed at 0 (--degrees 2,3)" in text and "beta_4 fixed at 0 (--degrees 2,3)" in text
    result.parameters()  # still a valid parameter set
    with pytest.raises(BenchDataError, match="--degrees 4,4"):
        force.read_force_bench(tmp_path / "force.csv", degrees=(4, 4))


def test_force_standard_errors_match_the_scatter_over_seeds(make_bench, tmp_path):
    """The stated standard error of alpha_0 (best determined) matches the scatter over repeated benches."""
    values, errors = [], []
    for seed in range(20, 32):
        make_bench(tmp_path / str(seed), seed)
        result = force.fit_force(force.read_force_bench(tmp_path / str(seed) / "force.csv"))
        values.append(result.value("muscle", "force_alpha")[0])
        errors.append(result.fitted[0].std_error)
    spread = float(np.std(values, ddof=1))
    assert 0.5 < spread / float(np.mean(errors)) < 2.0


# --------------------------------------------------------------------------------------------------------
# Volume, eq. (5)
# --------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_volume_within_1_percent(make_bench, tmp_path, seed):
    make_bench(tmp_path, seed)
    result = volume.fit_volume(volume.read_volume_bench(tmp_path / "volume.csv"))
    fitted = result.parameters().muscle
    assert fitted.volume_b0 + fitted.volume_b1 * BAR == pytest.approx(1.0, abs=1e-12)  # B(1 bar) = 1
    rel = np.abs(_volumes(fitted) / _paper_volumes(Muscle()) - 1.0)
    assert rel.max() <= 0.01


def test_volume_fit_is_exact_on_noiseless_data(tmp_path):
    m = Muscle()
    dl, p = (g.ravel() for g in np.meshgrid(np.linspace(0.0, 0.2, 9), np.linspace(2e5, 7e5, 6)))
    v = np.array([paper_model.volume(PlantParameters(), x, y) for x, y in zip(dl, p, strict=True)])
    path = _write_csv(tmp_path / "v.csv", {"contraction_m": dl, "pressure_pa": p, "volume_m3": v})
    result = volume.fit_volume(volume.read_volume_bench(path))
    np.testing.assert_allclose(result.value("muscle", "volume_a"), m.volume_a, rtol=1e-6)
    assert result.value("muscle", "volume_b1") == pytest.approx(m.volume_b1, rel=1e-6)
    assert result.value("muscle", "volume_b0") == pytest.approx(m.volume_b0, rel=1e-9)


# --------------------------------------------------------------------------------------------------------
# Valve, ISO 6358
# --------------------------------------------------------------------------------------------------------


def test_valve_flow_is_the_twins_model_per_path():
    """A choked fill row at 10 V: C rho_0 p_up through the supply path, minus the vent port's leakage."""
    ports = valve.PortPressures.nominal()
    v = TRUTH_VALVE
    got = valve.valve_flow(v, np.array([10.0]), np.array([7e5]), np.array([1.4e5]), ports)[0]
    _, c_vent = conductances(10.0, v.sonic_conductance, 5.0, 10.0, v.overlap, v.leakage)
    leak = iso6358_flow(
        c_vent,
        v.critical_ratio,
        v.reference_density,
        v.reference_temperature,
        1.4e5,
        1e5,
        Supply().temperature,
    )
    assert got == pytest.approx(v.sonic_conductance * v.reference_density * 7e5 - leak, rel=1e-12)
    vent = valve.valve_flow(v, np.array([0.0]), np.array([7e5]), np.array([1e5]), ports)[0]
    assert vent == pytest.approx(-v.sonic_conductance * v.reference_density * 7e5, rel=1e-12)


def test_valve_flow_is_the_paper_model_on_every_kind_of_bench_row(tmp_path):
    """Every row of a flow bench, the subsonic ones and the venting ones against a throttled exhaust too."""
    data = read_bench(paper_bench.make(tmp_path, 7)["valve_flow.csv"], valve.COLUMNS, min_rows=8)
    u, up, down = data["voltage_v"], data["upstream_pa"], data["downstream_pa"]
    venting, r = u < 5.0, down / up
    assert np.count_nonzero(venting & (down > 1.5 * ATMOSPHERE_PA) & (r > TRUTH_VALVE.critical_ratio)) > 20
    assert np.count_nonzero(~venting & (r > TRUTH_VALVE.critical_ratio)) > 20
    got = valve.valve_flow(paper_bench.RIG_VALVE, u, up, down, valve.PortPressures.nominal())
    want = [paper_bench.bench_flow(paper_bench.RIG, *row) for row in zip(u, up, down, strict=True)]
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("seed", [1, 2])
def test_valve_c_and_b_within_2_percent(make_bench, tmp_path, seed):
    make_bench(tmp_path, seed)
    result = valve.fit_valve(valve.read_valve_bench(tmp_path / "valve_flow.csv"))
    assert result.value("valve", "sonic_conductance") == pytest.approx(2.4e-8, rel=0.02)
    assert result.value("valve", "critical_ratio") == pytest.approx(0.35, rel=0.02)
    assert result.value("valve", "overlap") == pytest.approx(0.1, rel=0.1)
    assert result.value("valve", "leakage") == pytest.approx(0.01, rel=0.1)
    assert result.warnings == ()


def test_valve_warns_when_the_bench_never_leaves_the_choked_region(make_bench, tmp_path):
    make_bench(tmp_path, 1)
    data = read_bench(tmp_path / "valve_flow.csv", valve.COLUMNS, min_rows=8)
    keep = data["downstream_pa"] / data["upstream_pa"] <= 0.3
    path = _write_csv(tmp_path / "choked.csv", {c: data[c][keep] for c in valve.COLUMNS})
    result = valve.fit_valve(valve.read_valve_bench(path))
    assert any("subsonic" in w for w in result.warnings)
    b = next(e for e in result.fitted if e.symbol == "b")
    assert b.std_error > 0.05  # and its standard error says how little the data tell about it


# --------------------------------------------------------------------------------------------------------
# Files: identified.toml and report.md
# --------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("characteristic", ["force", "volume", "valve"])
def test_identified_toml_is_a_valid_partial_parameter_file(make_bench, tmp_path, characteristic):
    make_bench(tmp_path, 5)
    reader, fitter, name = {
        "force": (force.read_force_bench, force.fit_force, "force.csv"),
        "volume": (volume.read_volume_bench, volume.fit_volume, "volume.csv"),
        "valve": (valve.read_valve_bench, valve.fit_valve, "valve_flow.csv"),
    }[characteristic]
    result = fitter(reader(tmp_path / name))
    text = identified_toml(result, "2026-03-04")
    tables = tomllib.loads(text)
    params = PlantParameters()
    for table, entries in tables.items():
        group = getattr(params, table)
        assert set(entries) <= {f.name for f in dataclasses.fields(group)}
        group = dataclasses.replace(
            group, **{k: tuple(v) if isinstance(v, list) else v for k, v in entries.items()}
        )
        params = dataclasses.replace(params, **{table: group})
    assert params == result.parameters()
    path = tmp_path / "identified.toml"
    path.write_text(text)
    assert load_parameter_file(path) == result.parameters()  # through the validating loader too
    # Every fitted key says where it came from, with its unit and standard error(s).
    for e in result.fitted:
        line = next(x for x in text.splitlines() if x.startswith(f"{e.key} = "))
        assert f"# {e.unit}; identified from {tmp_path / name}, 2026-03-04, +-" in line
        assert f"{e.std_error:.3g}" in line


def test_report_lists_parameters_residuals_correlations_and_warnings(make_bench, tmp_path):
    make_bench(tmp_path, 6)
    result = force.fit_force(force.read_force_bench(tmp_path / "force.csv"))
    text = format_report(result, "2026-03-04")
    assert "| parameter | symbol | start value | identified value | standard error | unit |" in text
    for e in result.fitted:
        row = next(x for x in text.splitlines() if x.startswith(f"| `{e.name}` |"))
        assert f"{e.start:.6g}" in row and f"{e.value:.6g}" in row and f"{e.std_error:.6g}" in row
        assert row.endswith(f"| {e.unit} |")
    assert f"rms {result.residual_rms:.4g} N, max {result.residual_max:.4g} N" in text
    assert "## Correlation matrix" in text and "| alpha_0 | +1.000 |" in text
    assert "## Warnings" in text
    # The monomial coefficients of eq. (7) are strongly correlated, and the report says so plainly.
    assert "alpha_2 and alpha_3 are correlated" in text
    assert "what the data determine is the force curve" in text


def test_valve_fit_ranges_are_those_valve_accepts_less_the_unfittable_ends():
    """C_max above 0 (its range is open there), b up to 0.95, the overlap up to half the stroke.

    Valve declares C_max (0, 1e-5], b [0, 0.99], the overlap [0, 1] V and the leakage [0, 0.2].
    """
    lo, hi = valve._bounds(Valve())
    assert [name for name, _ in valve.FITTED] == ["sonic_conductance", "critical_ratio", "overlap", "leakage"]
    assert 0.0 < lo[0] <= 1e-3 * Valve().sonic_conductance
    assert lo[1:].tolist() == [0.0, 0.0, 0.0]
    assert hi.tolist() == [1e-5, 0.95, 1.0, 0.2]
    # a short stroke (5..6 V) caps the overlap at half of it: both ports must still open
    lo, hi = valve._bounds(Valve(max_voltage=6.0))
    assert hi.tolist() == [1e-5, 0.95, 0.5, 0.2]
    for name, a, b in zip([n for n, _ in valve.FITTED], lo, hi, strict=True):  # the ends are valid valves
        Valve(max_voltage=6.0, **{name: float(a)})
        Valve(max_voltage=6.0, **{name: float(b)})


def _coverage_rows(subsonic: int, choked: int, inside: int) -> tuple[np.ndarray, np.ndarray]:
    """Bench rows (voltage, pressure ratio) for the default valve (closed 5 V, overlap 0.1 V, b = 0.3).

    ``subsonic`` open rows above b + 0.05 and one exactly at it (not counted), ``choked`` open rows at or
    below b (one exactly at b, one just above b - 0.05), ``inside`` rows within the overlap; besides, rows
    just past the overlap but within 0.05 V of it (not open), at every kind of ratio.
    """
    b = Valve().critical_ratio
    open_u = [5.25, 4.0, 7.5, 9.0, 0.5]
    rows = [(open_u[k], [0.9, 0.6, 0.45, 0.8][k]) for k in range(subsonic)]
    rows += [(4.5, b + 0.05)]
    rows += [(open_u[k], [b, b - 0.04, 0.1, 0.2][k]) for k in range(choked)]
    rows += [(5.0 - [0.0, 0.1, 0.05][k], [b, 0.9, 0.2][k]) for k in range(inside)]
    rows += [(5.13, 0.9), (4.87, b), (5.12, 0.1)]
    u, r = np.array(rows).T
    return u, r


def test_valve_coverage_warnings_count_the_rows_of_each_region():
    """3 subsonic and 3 choked rows on the open stroke and 2 within the overlap suffice; one fewer warns."""
    v = Valve()
    assert valve._coverage_warnings(v, *_coverage_rows(3, 3, 2)) == []
    subsonic, choked, inside = (
        valve._coverage_warnings(v, *_coverage_rows(*n)) for n in ((2, 3, 2), (3, 2, 2), (3, 3, 1))
    )
    assert len(subsonic) == 1 and subsonic[0].startswith("Fewer than 3 subsonic rows")
    assert len(choked) == 1 and choked[0].startswith("Fewer than 3 choked rows")
    assert len(inside) == 1 and inside[0].startswith("Fewer than 2 rows inside the overlap")


def test_valve_fit_reports_measured_minus_fitted_and_the_idle_ports(make_bench, tmp_path):
    make_bench(tmp_path, 1)
    data = valve.read_valve_bench(tmp_path / "valve_flow.csv")
    ports = valve.PortPressures(supply_pa=6.5e5, exhaust_pa=1.2e5, temperature_k=Supply().temperature)
    result = valve.fit_valve(data, ports=ports)
    fitted = dataclasses.replace(Valve(), **{e.key: e.value for e in result.fitted})
    model = valve.valve_flow(fitted, data["voltage_v"], data["upstream_pa"], data["downstream_pa"], ports)
    np.testing.assert_allclose(
        result.residuals, (data["mass_flow_kg_s"] - model) * 1e3, rtol=1e-9, atol=1e-12
    )
    up, ratio = data["upstream_pa"] / 1e5, data["downstream_pa"] / data["upstream_pa"]
    assert result.notes[0] == (
        f"{len(up)} rows, voltage {data['voltage_v'].min():.2f} .. {data['voltage_v'].max():.2f} V, upstream "
        f"{up.min():.2f} .. {up.max():.2f} bar, pressure ratio {ratio.min():.3f} .. {ratio.max():.3f}."
    )
    assert "supply 6.5 bar when venting, exhaust 1.2 bar when filling" in result.notes[1]
