"""docs/parameters.md lists every plant parameter with its default value and unit, and its checks hold.

The document is parsed, not trusted: each dataclass section must have one row per field whose value and unit
are the code's defaults, each listed constant must have its value, and the consistency figures the document
states (section 10) are recomputed from the parameter set.
"""

from __future__ import annotations

import dataclasses
import importlib
import math
import re
from pathlib import Path

import numpy as np
import pytest

from pam_axis.fields import field_spec
from pam_axis.twin import params as params_module
from pam_axis.twin.params import (
    ATMOSPHERE_PA,
    FORCE_MAP_DATASHEET,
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
from pam_axis.twin.physics import kinematics, valve
from pam_axis.twin.physics.muscle import force_coefficients, muscle_force, volume

DOC = Path(__file__).resolve().parents[2] / "docs" / "parameters.md"
CONCEPTS = (Mechanics, Muscle, Supply, Valve, Friction, Sensors, Simulation)


def _sections(text: str) -> dict[str, str]:
    """Level-2 sections keyed by the dataclass their heading names: ``## 1. Mechanics (`Mechanics`)``."""
    out: dict[str, str] = {}
    for block in re.split(r"^## ", text, flags=re.M)[1:]:
        heading, _, body = block.partition("\n")
        match = re.search(r"\(`(\w+)`\)", heading)
        if match:
            out[match.group(1)] = body
    return out


def _rows(body: str) -> dict[str, list[str]]:
    """Table rows keyed by their first cell when it is a single backticked name."""
    rows: dict[str, list[str]] = {}
    for line in body.splitlines():
        if not line.startswith("|"):
            continue
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        match = re.fullmatch(r"`([\w.]+)`", cells[0])
        if match:
            assert match.group(1) not in rows, f"{match.group(1)} listed twice"
            rows[match.group(1)] = cells
    return rows


def _number(cell: str) -> float | tuple[float, ...] | str | None:
    if cell == "None":  # an optional field that is not given
        return None
    if cell.startswith('"') and cell.endswith('"'):  # the choice of a structure
        return cell[1:-1]
    if cell.startswith("["):
        return tuple(float(x) for x in cell.strip("[]").split(","))
    return float(cell)


def _same(doc_value: float | tuple[float, ...] | str | None, code_value: object) -> bool:
    if code_value is None or isinstance(code_value, str) or isinstance(doc_value, str | None):
        return doc_value == code_value
    if isinstance(code_value, tuple):
        return (
            isinstance(doc_value, tuple)
            and len(doc_value) == len(code_value)
            and all(
                math.isclose(d, c, rel_tol=1e-12, abs_tol=0.0)
                for d, c in zip(doc_value, code_value, strict=True)
            )
        )
    return not isinstance(doc_value, tuple) and math.isclose(doc_value, code_value, rel_tol=1e-12)


@pytest.fixture(scope="module")
def doc_text() -> str:
    return DOC.read_text(encoding="utf-8")


@pytest.mark.parametrize("cls", CONCEPTS, ids=lambda c: c.__name__)
def test_every_field_is_documented_with_its_default_and_unit(doc_text: str, cls: type) -> None:
    sections = _sections(doc_text)
    assert cls.__name__ in sections, f"docs/parameters.md has no section for {cls.__name__}"
    rows = {k: v for k, v in _rows(sections[cls.__name__]).items() if "." not in k}
    fields = {f.name: f for f in dataclasses.fields(cls)}
    assert set(rows) == set(fields), (
        f"{cls.__name__}: missing {sorted(set(fields) - set(rows))}, "
        f"unknown {sorted(set(rows) - set(fields))}"
    )
    for name, f in fields.items():
        _, _symbol, value, unit, source, reasoning = rows[name]
        assert _same(_number(value), f.default), f"{cls.__name__}.{name}: doc {value}, code {f.default!r}"
        spec = field_spec(f)
        assert spec is not None, f"{cls.__name__}.{name} is not declared"
        want = spec.unit or "-"  # a choice has no unit
        assert unit == want, f"{cls.__name__}.{name}: doc unit {unit!r}, code {spec.unit!r}"
        assert source and reasoning, f"{cls.__name__}.{name}: source and reasoning must be given"


def test_every_parameter_concept_has_a_section(doc_text: str) -> None:
    nested = {type(getattr(PlantParameters(), f.name)) for f in dataclasses.fields(PlantParameters)}
    assert nested == set(CONCEPTS)
    assert set(_sections(doc_text)) == {c.__name__ for c in CONCEPTS}


def _resolve(dotted: str) -> object:
    module_name, _, rest = dotted.rpartition(".")
    attrs: list[str] = []
    while True:
        try:
            obj: object = importlib.import_module(module_name)
            break
        except ModuleNotFoundError:
            module_name, _, last = module_name.rpartition(".")
            attrs.insert(0, last)
    for attr in [*attrs, rest]:
        obj = obj[attr] if isinstance(obj, dict) else getattr(obj, attr)
    return obj


def test_listed_constants_have_their_values(doc_text: str) -> None:
    rows = {k: v for k, v in _rows(doc_text).items() if k.startswith("pam_axis.")}
    assert len(rows) >= 10
    for dotted, cells in rows.items():
        assert _same(_number(cells[1]), _resolve(dotted)), f"{dotted}: doc {cells[1]}"


def test_derived_quantities_are_the_stated_ones() -> None:
    p = PlantParameters()
    assert p.frame_mount_offset == pytest.approx(0.78, rel=1e-12)
    assert p.mechanics.rocker_com == pytest.approx(0.375, rel=1e-12)
    assert p.simulation.substeps == 4
    assert params_module.BAR == ATMOSPHERE_PA == 1.0e5


# ----------------------------------------------------------------------------------------------------
# Consistency checks of section 10 that no other test covers
# ----------------------------------------------------------------------------------------------------


def _force_bar(fm: dict[str, tuple[float, ...]], kappa: float, p_gauge_bar: float) -> float:
    """Eq. (7) in the datasheet form: kappa and gauge pressure in bar, N."""
    fbar = sum(a * kappa**m for m, a in enumerate(fm["alpha"]))
    return fbar * p_gauge_bar - sum(b * kappa**n for n, b in enumerate(fm["beta"]))


def test_fit_a_gives_the_datasheet_maximum_force() -> None:
    mus = Muscle()
    fa, fb = force_coefficients(mus)
    f_max = muscle_force(fa, fb, 0.0, ATMOSPHERE_PA + 6.0e5)[0]
    assert f_max == pytest.approx(_force_bar(FORCE_MAP_DATASHEET, 0.0, 6.0), rel=1e-12)
    assert f_max == pytest.approx(1516.0, abs=1.0)
    assert abs(f_max - mus.max_force) < 0.02 * mus.max_force


def test_fit_b_is_a_large_identification_error() -> None:
    kappas, pressures = np.linspace(0.0, 0.25, 26), np.linspace(0.0, 6.0, 13)
    diff = [
        _force_bar(FORCE_MAP_DATASHEET, k, p) - _force_bar(FORCE_MAP_MEASURED, k, p)
        for k in kappas
        for p in pressures
    ]
    assert 60.0 < float(np.sqrt(np.mean(np.square(diff)))) < 90.0
    a, b = _force_bar(FORCE_MAP_DATASHEET, 0.15, 4.0), _force_bar(FORCE_MAP_MEASURED, 0.15, 4.0)
    assert a == pytest.approx(310.0, abs=1.0) and b == pytest.approx(250.0, abs=1.0)
    assert (a - b) / a == pytest.approx(0.2, abs=0.01)


def test_volume_is_consistent_with_fit_a_by_virtual_work() -> None:
    mus = Muscle()
    fa, fb = force_coefficients(mus)
    va, b0, b1 = mus.volume_a, mus.volume_b0, mus.volume_b1
    for kappa, v_cm3 in zip((0.0, 0.05, 0.10, 0.15, 0.20, 0.25), (271, 367, 448, 514, 563, 596), strict=True):
        assert volume(va, b0, b1, kappa * mus.length, ATMOSPHERE_PA)[0] == pytest.approx(
            v_cm3 * 1e-6, abs=0.5e-6
        )
    # Virtual work of a lossless muscle, F d(dl) = p_g dV: dV/d(dl) = dF/dp.
    for kappa in np.linspace(0.0, 0.20, 9):
        dl = kappa * mus.length
        dv_ddl = volume(va, b0, b1, dl, ATMOSPHERE_PA)[2]
        df_dp = muscle_force(fa, fb, dl, ATMOSPHERE_PA)[2]
        assert dv_ddl == pytest.approx(df_dp, rel=0.06)
    # b_0 + b_1 p = 1 at atmospheric pressure, +6 % at 7 bar.
    assert b0 + b1 * ATMOSPHERE_PA == pytest.approx(1.0, rel=1e-12)
    assert b0 + b1 * 7e5 == pytest.approx(1.06, rel=1e-12)


def test_conductance_gives_the_catalogue_nominal_flow() -> None:
    """ISO 6358 nominal flow of reference air, 7 bar absolute upstream, 6 bar downstream: 700 l/min."""
    v, s = Valve(), Supply()
    mdot = valve.iso6358_flow(
        v.sonic_conductance,
        v.critical_ratio,
        v.reference_density,
        v.reference_temperature,
        7e5,
        6e5,
        s.temperature,
    )
    q_l_min = mdot / v.reference_density * 1e3 * 60.0
    assert q_l_min == pytest.approx(700.0, rel=0.01)


@pytest.mark.parametrize(("mass", "capability"), [(18.0, 8.2), (43.0, 3.6)])
def test_acceleration_capability_at_the_centre(mass: float, capability: float) -> None:
    """One muscle at 7 bar, the other vented to 1 bar (its force clipped at 0: a tendon cannot push)."""
    p = PlantParameters().with_carriage_mass(mass)
    mech, mus = p.mechanics, p.muscle
    fa, fb = force_coefficients(mus)
    tau = 0.0
    for side, pressure in (
        (kinematics.LEFT, p.supply.supply_pressure),
        (kinematics.RIGHT, p.supply.exhaust_pressure),
    ):
        dl, dl_dphi, _ = kinematics.contraction(
            0.0, mus.length, mech.mount_height, p.frame_mount_offset, mech.rocker_mount_offset, side
        )
        tau += max(muscle_force(fa, fb, dl, pressure)[0], 0.0) * dl_dphi
    inertia = (
        mech.carriage_mass * mech.lever_length**2 + mech.rocker_inertia + mech.rod_mass * mech.mount_height**2
    )
    # z_C = l tan(phi): at phi = 0, z_C'' = l phi'' (gravity and velocity terms of eq. (1) vanish at rest).
    assert tau / inertia * mech.lever_length == pytest.approx(capability, abs=0.05)
