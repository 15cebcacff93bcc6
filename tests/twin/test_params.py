"""The parameter set: every validation error names the field and the bad value; derived values."""

from __future__ import annotations

import dataclasses
import json
import math
import re

import pytest

from pam_axis.fields import field_spec
from pam_axis.twin.params import (
    FORCE_MAP_MEASURED,
    Friction,
    Mechanics,
    Muscle,
    PlantParameters,
    Sensors,
    Simulation,
    Supply,
    Valve,
)

CONCEPTS = (Mechanics, Muscle, Supply, Valve, Friction, Sensors, Simulation)


def _ranged_fields() -> list[tuple[type, str, float | None, float | None, bool]]:
    out = []
    for cls in CONCEPTS:
        for f in dataclasses.fields(cls):
            spec = field_spec(f)
            if spec is not None and spec.kind == "float":
                b = spec.bounds
                out.append((cls, f.name, b.lo, b.hi, b.lo_open))
    return out


RANGED = _ranged_fields()
IDS = [f"{c.__name__}.{n}" for c, n, *_ in RANGED]


def test_defaults_validate() -> None:
    params = PlantParameters()
    assert params.mechanics.carriage_mass == 18.0
    assert params.supply.supply_pressure == 7e5
    assert params.simulation.substeps == round(2e-3 / params.simulation.timestep)


@pytest.mark.parametrize(("cls", "name", "lo", "hi", "lo_open"), RANGED, ids=IDS)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_rejected(cls: type, name: str, lo: float, hi: float, lo_open: bool, bad: float) -> None:
    with pytest.raises(ValueError, match=rf"{cls.__name__}\.{name} must be finite and .*, got {bad!r}"):
        cls(**{name: bad})


@pytest.mark.parametrize(("cls", "name", "lo", "hi", "lo_open"), RANGED, ids=IDS)
def test_below_range_rejected(cls: type, name: str, lo: float, hi: float, lo_open: bool) -> None:
    if lo is None:
        pytest.skip("no lower bound")  # pragma: no cover - every field has one today
    bad = lo if lo_open else lo - max(abs(lo), 1.0) * 1e-3
    with pytest.raises(ValueError, match=rf"{cls.__name__}\.{name} = .* out of range"):
        cls(**{name: bad})


@pytest.mark.parametrize(("cls", "name", "lo", "hi", "lo_open"), RANGED, ids=IDS)
def test_above_range_rejected(cls: type, name: str, lo: float, hi: float, lo_open: bool) -> None:
    if hi is None:
        pytest.skip("no upper bound")  # pragma: no cover
    with pytest.raises(
        ValueError, match=rf"{cls.__name__}\.{name} = .* out of range: must be in [\[(].*, {hi:g}\]"
    ):
        cls(**{name: hi + max(abs(hi), 1.0) * 1e-3})


@pytest.mark.parametrize("bad", ["18", True, None])
def test_non_numbers_rejected(bad: object) -> None:
    with pytest.raises(ValueError, match=re.escape("Mechanics.carriage_mass must be a number")):
        Mechanics(carriage_mass=bad)  # type: ignore[arg-type]


def test_named_cases_of_the_issue() -> None:
    with pytest.raises(ValueError, match=r"Mechanics\.carriage_mass = -1\.0 kg is out of range"):
        Mechanics(carriage_mass=-1.0)
    with pytest.raises(
        ValueError, match=r"Mechanics\.rest_contraction = 0\.3 is out of range: must be in \[0, 0\.25\]$"
    ):
        Mechanics(rest_contraction=0.3)
    with pytest.raises(ValueError, match=r"Muscle\.max_contraction = 0\.26"):
        Muscle(max_contraction=0.26)
    with pytest.raises(ValueError, match=r"Supply\.supply_pressure = 800000\.0 Pa is out of range"):
        Supply(supply_pressure=8e5)
    with pytest.raises(ValueError, match=r"Supply\.exhaust_pressure = 50000\.0 Pa is out of range"):
        Supply(exhaust_pressure=0.5e5)


def test_tuple_coefficients_checked() -> None:
    with pytest.raises(ValueError, match=r"Muscle\.force_alpha\[1\] must be finite"):
        Muscle(force_alpha=(1.0, math.nan, 1.0, 1.0))
    with pytest.raises(ValueError, match="force_alpha needs 4 and force_beta 5"):
        Muscle(force_alpha=(1.0, 2.0, 3.0))
    with pytest.raises(ValueError, match="force_alpha needs 4 and force_beta 5"):
        Muscle(force_beta=(1.0, 2.0))
    with pytest.raises(ValueError, match="volume_a needs 4"):
        Muscle(volume_a=(1e-4, 1e-3))


def test_cross_field_checks() -> None:
    with pytest.raises(ValueError, match=re.escape("workspace = 0.45 m must lie inside the end stops")):
        Mechanics(workspace=0.45)
    with pytest.raises(ValueError, match=re.escape("rocker_inertia = 0.2 kg m^2 is below m_R s_R^2")):
        Mechanics(rocker_inertia=0.2)
    with pytest.raises(ValueError, match=re.escape("supply_pressure = 200000.0 Pa must exceed the exhaust")):
        Supply(supply_pressure=2e5, exhaust_pressure=3e5)
    with pytest.raises(ValueError, match=re.escape("closed_voltage = 10.0 V must lie inside")):
        Valve(closed_voltage=10.0)
    with pytest.raises(ValueError, match=re.escape("overlap = 0.5 V leaves no stroke")):
        Valve(closed_voltage=9.5, overlap=0.5)
    with pytest.raises(ValueError, match="not a whole number of timesteps"):
        Simulation(timestep=3e-4)
    # (PlantParameters: "frame mounts must lie outside the rocker mounts" cannot trigger: a = b + l_M (1 - k0)
    # exceeds b for every valid muscle length and rest contraction.)


def test_frozen() -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        PlantParameters().mechanics.carriage_mass = 20.0  # type: ignore[misc]


def test_derived_numbers() -> None:
    params = PlantParameters()
    assert params.frame_mount_offset == pytest.approx(0.06 + 0.8 * 0.9)
    assert params.mechanics.rocker_com == pytest.approx(0.375)


def test_variations_are_relative_and_exact() -> None:
    nominal = PlantParameters()
    heavy = nominal.with_carriage_mass(43.0)
    assert heavy.mechanics.carriage_mass == 43.0
    assert nominal.mechanics.carriage_mass == 18.0
    assert heavy.with_carriage_mass(18.0) == nominal
    with pytest.raises(ValueError, match="carriage_mass"):
        nominal.with_carriage_mass(-5.0)
    measured = Muscle.with_force_map("measured")
    assert measured.force_alpha == FORCE_MAP_MEASURED["alpha"]
    with pytest.raises(ValueError, match="force_map = 'fit_c' is not one of"):
        Muscle.with_force_map("fit_c")


def test_describe_is_plain_json_with_units_and_sources() -> None:
    tree = PlantParameters().describe()
    text = json.dumps(tree)
    back = json.loads(text)
    entry = back["mechanics"]["carriage_mass"]
    assert entry == {"value": 18.0, "unit": "kg", "source": "paper", "description": "m_C"}
    assert back["derived"]["frame_mount_offset"]["value"] == pytest.approx(0.78)
    for concept in ("mechanics", "muscle", "supply", "valve", "friction", "sensors", "simulation"):
        for name, e in back[concept].items():
            assert e["unit"] and e["source"], f"{concept}.{name} lacks a unit or source"
