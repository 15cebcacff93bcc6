"""Sweep specs and variations: validation, expansion into samples with explicit seeds, explicit operations."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from pam_axis.scenarios.sweeps.spec import SpecError, load_spec, parse_spec
from pam_axis.scenarios.sweeps.variations import VARIATIONS, apply_variations
from pam_axis.twin.params import FORCE_MAP_MEASURED, PlantParameters

SWEEPS = Path(__file__).resolve().parents[3] / "scenarios" / "builtin" / "sweeps"

MC = {
    "name": "mc",
    "monte_carlo": {
        "samples": 16,
        "seed": 7,
        "force_map_scale": {"uniform": [0.9, 1.1]},
        "friction_scale": {"log_uniform": [0.5, 2.0]},
        "force_map": {"choice": ["datasheet", "measured"]},
    },
}


# -- variations ---------------------------------------------------------------------------------------------


def test_each_plant_variation_changes_only_its_field_relative_to_nominal() -> None:
    nominal = PlantParameters()
    heavy = nominal.with_carriage_mass(30.0)
    cases = {
        "carriage_mass_kg": (43.0, lambda p: p.mechanics.carriage_mass, 43.0),
        "force_map_scale": (1.1, lambda p: p.muscle.force_alpha[0], 1.1 * nominal.muscle.force_alpha[0]),
        "hysteresis_scale": (2.0, lambda p: p.muscle.hysteresis, 2.0 * nominal.muscle.hysteresis),
        "friction_scale": (
            0.5,
            lambda p: p.friction.carriage_viscous,
            0.5 * nominal.friction.carriage_viscous,
        ),
        "valve_conductance_scale": (
            0.8,
            lambda p: p.valve.sonic_conductance,
            0.8 * nominal.valve.sonic_conductance,
        ),
        "valve_critical_ratio_scale": (
            1.2,
            lambda p: p.valve.critical_ratio,
            1.2 * nominal.valve.critical_ratio,
        ),
        "supply_pressure_bar": (6.0, lambda p: p.supply.supply_pressure, 6.0e5),
        "pressure_noise_scale": (
            3.0,
            lambda p: p.sensors.pressure_noise,
            3.0 * nominal.sensors.pressure_noise,
        ),
        "pressure_sensor_offset_bar": (0.05, lambda p: p.sensors.pressure_offset, 5.0e3),
    }
    for name, (value, get, expected) in cases.items():
        applied = apply_variations({name: value}, nominal)
        assert get(applied.plant) == pytest.approx(expected, rel=1e-12), name
        assert applied.controller == {}
        # every other part of the parameter set is untouched
        changed = [
            part
            for part in ("mechanics", "muscle", "supply", "valve", "friction", "sensors", "simulation")
            if getattr(applied.plant, part) != getattr(nominal, part)
        ]
        assert len(changed) == 1, (name, changed)
    assert apply_variations(
        {"carriage_mass_add_kg": 25.0}, heavy
    ).plant.mechanics.carriage_mass == pytest.approx(55.0, rel=1e-12)
    assert apply_variations({"carriage_mass_add_kg": 25.0}).plant.mechanics.carriage_mass == pytest.approx(
        43.0, rel=1e-12
    )
    assert PlantParameters() == nominal  # the nominal set is never mutated


def test_force_map_switch_then_scale_and_friction_scales_every_term() -> None:
    p = apply_variations({"force_map_scale": 0.9, "force_map": "measured"}).plant
    assert p.muscle.force_alpha == pytest.approx([0.9 * a for a in FORCE_MAP_MEASURED["alpha"]])
    assert p.muscle.force_beta == pytest.approx([0.9 * b for b in FORCE_MAP_MEASURED["beta"]])
    f = apply_variations({"friction_scale": 2.0}).plant.friction
    nominal = PlantParameters().friction
    assert (f.carriage_coulomb, f.carriage_viscous, f.pivot_coulomb) == pytest.approx(
        (2 * nominal.carriage_coulomb, 2 * nominal.carriage_viscous, 2 * nominal.pivot_coulomb)
    )


def test_controller_variations_are_overrides_and_leave_the_plant_alone() -> None:
    applied = apply_variations({"observer": False, "horizon_steps": 50, "observer_gain_n_m_s": -400.0})
    assert applied.plant == PlantParameters()
    assert applied.controller == {"observer": False, "horizon_steps": 50, "observer_gain_n_m_s": -400.0}


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"carriage_mass_kg": -5.0}, "carriage_mass_kg = -5.0 is out of range"),
        ({"carriage_mass_add_kg": -20.0}, "gives an invalid plant"),
        ({"mass": 20.0}, "unknown variation 'mass'"),
        ({"force_map": "fit_c"}, "force_map = 'fit_c' is not one of"),
        ({"horizon_steps": 7.5}, "horizon_steps must be an integer"),
        ({"observer": 1}, "observer must be true or false"),
        ({"observer_gain_n_m_s": 500.0}, "observer_gain_n_m_s = 500.0 is out of range"),
        ({"carriage_mass_kg": 20.0, "carriage_mass_add_kg": 5.0}, "set the same quantity"),
        ({"friction_scale": math.nan}, "friction_scale must be finite"),
    ],
)
def test_bad_variation_values_are_rejected_with_the_name(values: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message.replace("(", r"\(")):
        apply_variations(values)


# -- specs --------------------------------------------------------------------------------------------------


def test_grid_is_the_cartesian_product_with_explicit_seeds() -> None:
    spec = parse_spec(
        {
            "name": "g",
            "seed": 100,
            "grid": {
                "carriage_mass_kg": {"start": 10.0, "stop": 45.0, "step": 5.0},
                "observer": [True, False],
            },
        }
    )
    samples = spec.samples()
    assert len(samples) == 16
    assert [s.index for s in samples] == list(range(16))
    assert [s.seed for s in samples] == list(range(100, 116))
    assert samples[0].values == {"carriage_mass_kg": 10.0, "observer": True}
    assert samples[1].values == {"carriage_mass_kg": 10.0, "observer": False}
    assert samples[-1].values == {"carriage_mass_kg": 45.0, "observer": False}
    assert spec.columns == ["carriage_mass_kg", "observer"]


def test_monte_carlo_draws_are_reproducible_in_range_and_independent_of_the_count() -> None:
    a = parse_spec(MC).samples()
    b = parse_spec(MC).samples()
    assert [s.values for s in a] == [s.values for s in b]
    fewer = parse_spec({**MC, "monte_carlo": {**MC["monte_carlo"], "samples": 5}}).samples()
    assert [s.values for s in fewer] == [s.values for s in a[:5]]
    other = parse_spec({**MC, "monte_carlo": {**MC["monte_carlo"], "seed": 8}}).samples()
    assert [s.values for s in other] != [s.values for s in a]
    scales = np.array([s.values["force_map_scale"] for s in a])
    friction = np.array([s.values["friction_scale"] for s in a])
    assert np.all((scales >= 0.9) & (scales <= 1.1)) and np.ptp(scales) > 0.05
    assert np.all((friction >= 0.5) & (friction <= 2.0))
    assert {s.values["force_map"] for s in a} == {"datasheet", "measured"}


def test_grid_with_monte_carlo_shares_the_draws_across_grid_points() -> None:
    spec = parse_spec({**MC, "grid": {"carriage_mass_kg": [18.0, 43.0]}})
    samples = spec.samples()
    assert len(samples) == 32
    light, heavy = samples[:16], samples[16:]
    assert {s.values["carriage_mass_kg"] for s in light} == {18.0}
    for x, y in zip(light, heavy, strict=True):
        assert {k: v for k, v in x.values.items() if k != "carriage_mass_kg"} == {
            k: v for k, v in y.values.items() if k != "carriage_mass_kg"
        }


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"name": "x", "grid": {"mass_kg": [1.0]}}, "grid.mass_kg is not a known variation"),
        (
            {"name": "x", "grid": {"carriage_mass_kg": [18.0, -5.0]}},
            "carriage_mass_kg = -5.0 is out of range",
        ),
        ({"name": "x", "grid": {"carriage_mass_kg": []}}, "grid.carriage_mass_kg is empty"),
        ({"name": "x", "grid": {}}, r"\[grid\] is empty"),
        ({"name": "x"}, "defines no samples"),
        ({"grid": {"carriage_mass_kg": [18.0]}}, "name is missing"),
        ({"name": "x", "grid": {"carriage_mass_kg": [18.0]}, "colour": 1}, "unknown key 'colour'"),
        ({"name": "x", "monte_carlo": {"samples": 0, "friction_scale": {"uniform": [1, 2]}}}, "samples = 0"),
        ({"name": "x", "monte_carlo": {"samples": 4}}, "varies nothing"),
        ({"name": "x", "monte_carlo": {"samples": 4, "friction_scale": {"uniform": [2.0, 1.0]}}}, "lo < hi"),
        ({"name": "x", "monte_carlo": {"samples": 4, "friction_scale": {"gauss": [1, 2]}}}, "must be one of"),
        (
            {"name": "x", "monte_carlo": {"samples": 4, "carriage_mass_kg": {"uniform": [-1.0, 20.0]}}},
            "carriage_mass_kg = -1.0 is out of range",
        ),
        ({"name": "x", "fixed": {"friction_scale": 1.0}, "grid": {"friction_scale": [1.0]}}, "already set"),
        (
            {"name": "x", "grid": {"carriage_mass_kg": {"start": 10.0, "stop": 5.0, "step": 1.0}}},
            "stop >= start",
        ),
        ({"name": "x", "duration_s": -1.0, "grid": {"carriage_mass_kg": [18.0]}}, "duration_s = -1.0"),
        ({"name": "x", "grid": {"carriage_mass_add_kg": [-30.0]}}, "gives an invalid plant"),
    ],
)
def test_bad_specs_fail_with_a_one_line_error_naming_the_key(data: dict, message: str) -> None:
    with pytest.raises(SpecError, match=message) as info:
        parse_spec(data).samples()
    assert "\n" not in str(info.value)


def test_spec_files_shipped_with_the_project_are_valid() -> None:
    files = sorted(SWEEPS.glob("*.toml"))
    assert {f.stem for f in files} >= {"mass_grid", "monte_carlo"}
    for f in files:
        assert load_spec(f).samples(), f
    mc = load_spec(SWEEPS / "monte_carlo.toml")
    assert mc.mc_samples == 64 and len(mc.samples()) == 64
    masses = [s.values["carriage_mass_kg"] for s in mc.samples()]
    assert 18.0 <= min(masses) and max(masses) <= 43.0
    grid = load_spec(SWEEPS / "mass_grid.toml").grid["carriage_mass_kg"]
    assert min(grid) == 10.0 and max(grid) == 45.0 and {18.0, 25.0, 43.0} <= set(grid)


def test_unreadable_spec_files(tmp_path: Path) -> None:
    with pytest.raises(SpecError, match="no such sweep spec"):
        load_spec(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = [unclosed\n")
    with pytest.raises(SpecError, match="not valid TOML"):
        load_spec(bad)


def test_every_variation_is_documented_and_typed() -> None:
    for name, var in VARIATIONS.items():
        assert var.doc and var.kind in (float, int, bool, str), name
        assert (var.apply is not None) == (var.target == "plant"), name
