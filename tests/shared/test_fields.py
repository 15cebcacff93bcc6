"""The one field declaration (pam_axis.fields): what it refuses, and that every validated class uses it."""

from __future__ import annotations

import dataclasses
import inspect
import math
import sys
from dataclasses import dataclass

import pytest

from pam_axis.control.config import ControllerConfig
from pam_axis.errors import InputError
from pam_axis.fields import FIELD, FieldSpec, Style, check_field, check_fields, declare, field_spec
from pam_axis.scenarios.schema.keys import Section
from pam_axis.scenarios.schema.scenario import ControllerSpec, PlantSpec, TrajectorySpec
from pam_axis.scenarios.sweeps import spec as sweep_spec
from pam_axis.twin import params
from pam_axis.twin.identification.dynamics import DynamicsSettings, IdentificationError
from pam_axis.validation import Bounds


class _Bad(InputError):
    pass


@dataclass(frozen=True)
class _Example:
    mass: float = declare(18.0, "float", Bounds(0.0, 500.0, lo_open=True, unit="kg"), doc="m_C")
    ratio: float = declare(0.5, "float", Bounds(0.0, 1.0, hi_open=True))
    steps: int = declare(75, "int", Bounds(2, 500))
    on: bool = declare(True, "bool")
    method: str = declare("paper", "str", Bounds(choices=("paper", "rti")))
    scales: tuple[float, ...] = declare([1.0, 2.0], "floats", Bounds(0.0, lo_open=True), length=2)
    offsets: tuple[float, ...] = declare((0.0,), "floats", Bounds(-1.0, 1.0, unit="m"), outside="too far")
    stride: float | None = declare(None, "float", Bounds(0.0, 10.0, lo_open=True, unit="s"), optional=True)

    def __post_init__(self) -> None:
        check_fields(self, "Example.", Style(error=_Bad, show_unit=True))


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"mass": -1.0}, "Example.mass = -1.0 kg is out of range: must be in (0, 500] kg"),
        ({"mass": 0.0}, "Example.mass = 0.0 kg is out of range: must be in (0, 500] kg"),
        ({"mass": 500.5}, "Example.mass = 500.5 kg is out of range: must be in (0, 500] kg"),
        ({"mass": math.nan}, "Example.mass must be finite and in (0, 500] kg, got nan"),
        ({"mass": "18"}, "Example.mass must be a number in (0, 500] kg, got '18'"),
        ({"mass": True}, "Example.mass must be a number in (0, 500] kg, got True"),
        ({"ratio": 1.0}, "Example.ratio = 1.0 is out of range: must be in [0, 1)"),
        ({"steps": 1}, "Example.steps = 1 is out of range: must be in [2, 500]"),
        ({"steps": 2.5}, "Example.steps must be an integer in [2, 500], got 2.5"),
        ({"steps": True}, "Example.steps must be an integer in [2, 500], got True"),
        ({"on": 1}, "Example.on must be true or false, got 1"),
        ({"method": "fast"}, "Example.method = 'fast' is not one of 'paper', 'rti'"),
        ({"scales": (1.0,)}, "Example.scales = (1.0,) must be 2 numbers, each > 0"),
        ({"scales": (1.0, 0.0)}, "Example.scales[1] = 0.0 is out of range: must be > 0"),
        ({"offsets": ()}, "Example.offsets must be a non-empty list of numbers, got ()"),
        ({"offsets": 0.5}, "Example.offsets must be a non-empty list of numbers, got 0.5"),
        ({"offsets": [0.5, 2.0]}, "Example.offsets[1] = 2.0 m is too far: must be in [-1, 1] m"),
        ({"stride": 0.0}, "Example.stride = 0.0 s is out of range: must be in (0, 10] s"),
    ],
)
def test_a_bad_value_is_refused_with_one_line_naming_the_field(changes: dict, message: str) -> None:
    with pytest.raises(_Bad) as info:
        _Example(**changes)
    assert str(info.value) == message
    assert "\n" not in str(info.value)


def test_accepted_values_are_normalised_and_open_bounds_honoured() -> None:
    ex = _Example(mass=1e-9, ratio=0.0, steps=2, scales=[1, 2], offsets=[-1, 1], stride=10)
    assert (ex.mass, ex.ratio, ex.steps, ex.stride) == (1e-9, 0.0, 2, 10.0)
    assert ex.scales == (1.0, 2.0) and type(ex.scales[0]) is float
    assert ex.offsets == (-1.0, 1.0) and type(ex.stride) is float
    assert _Example().scales == (1.0, 2.0)  # a list default is kept as a tuple
    assert _Example(stride=None).stride is None


def test_the_declaration_is_in_the_field_metadata() -> None:
    f = {f.name: f for f in dataclasses.fields(_Example)}["mass"]
    assert set(f.metadata) == {FIELD}
    spec = field_spec(f)
    assert spec == FieldSpec("float", Bounds(0.0, 500.0, lo_open=True, unit="kg"), doc="m_C")
    assert spec.unit == "kg" and field_spec(f.metadata) is spec
    assert field_spec(dataclasses.field(default=1)) is None


def test_file_bounds_close_the_range_to_the_key_range() -> None:
    spec = FieldSpec("float", Bounds(0.0, lo_open=True, unit="s"), key="t_s", key_range=(5e-4, 1e-2))
    assert spec.file_bounds == Bounds(5e-4, 1e-2, unit="s")
    assert FieldSpec("float", Bounds(1.0)).file_bounds == Bounds(1.0)


def test_a_declaration_error_is_refused() -> None:
    with pytest.raises(ValueError, match="field kind 'number' is not one of"):
        FieldSpec("number")
    with pytest.raises(ValueError, match="a float field cannot have choices"):
        FieldSpec("float", Bounds(choices=("a",)))


def test_styles() -> None:
    choice = FieldSpec("str", Bounds(choices=("a", "b")))
    with pytest.raises(InputError, match=r"^x = 5 is not one of 'a', 'b'$"):
        check_field("x", 5, choice)
    with pytest.raises(InputError, match=r"^x must be a string, got 5$"):
        check_field("x", 5, choice, Style(strings=True))
    with pytest.raises(InputError, match=r"^x must be a scenario, got 5$"):
        check_field("x", 5, FieldSpec("str", noun="a scenario"))
    vector = FieldSpec("floats")
    with pytest.raises(InputError, match=r"^v must be a non-empty tuple of numbers, got \[1\.0\]$"):
        check_field("v", [1.0], vector, Style(sequences=(tuple,)))
    kept = check_field("v", (1, 2), vector, Style(store=False))
    assert kept == (1.0, 2.0)
    accepted = Style(error=_Bad, accepted=True)
    for spec, value, text in [
        (FieldSpec("float", Bounds(0.0, 1e5, lo_open=True, unit="Pa")), 2e5, "(0, 1e5] Pa"),
        (FieldSpec("float", Bounds(1e-7, 0.1)), math.nan, "[1e-7, 0.1]"),
        (FieldSpec("int", Bounds(1, 100)), 0, "1..100"),
        (FieldSpec("float", Bounds(0.0)), -1.0, ">= 0"),
    ]:
        with pytest.raises(_Bad) as info:
            check_field("k", value, spec, accepted)
        assert str(info.value) == f"k = {value!r} is out of range: accepted {text}"
    with pytest.raises(_Bad, match=r"^k must be a number in \[0, 1\], got 'a'$"):
        check_field("k", "a", FieldSpec("float", Bounds(0.0, 1.0)), accepted)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"window_s": 5.0}, "window_s = 5.0 is out of range: accepted [0.02, 1] s"),
        ({"stride_s": 0.0}, "stride_s = 0.0 is out of range: accepted (0, 10] s"),
        ({"position_scale_m": 0.02}, "position_scale_m = 0.02 is out of range: accepted (0, 0.01] m"),
        ({"pressure_scale_pa": 0.0}, "pressure_scale_pa = 0.0 is out of range: accepted (0, 1e5] Pa"),
        ({"rate_window_s": 0.001}, "rate_window_s = 0.001 is out of range: accepted [0.004, 0.5] s"),
        ({"history_periods": 101}, "history_periods = 101 is out of range: accepted 1..100"),
        ({"max_evaluations": 1}, "max_evaluations = 1 is out of range: accepted 2..1000"),
        ({"relative_step": 1.0}, "relative_step = 1.0 is out of range: accepted [1e-7, 0.1]"),
        ({"cost_tolerance": 0.0}, "cost_tolerance = 0.0 is out of range: accepted [1e-12, 0.1]"),
        ({"window_s": math.nan}, "window_s = nan is out of range: accepted [0.02, 1] s"),
    ],
)
def test_identification_settings_keep_their_messages(changes: dict, message: str) -> None:
    with pytest.raises(IdentificationError) as info:
        DynamicsSettings(**changes)
    assert str(info.value) == message


def test_identification_settings_keep_the_values_given() -> None:
    s = DynamicsSettings(window_s=1, stride_s=None, pressure_scale_pa=1e5)
    assert type(s.window_s) is int and s.stride_s is None and s.pressure_scale_pa == 1e5


# ----------------------------------------------------------------------------------------------------------
# Every validated class declares every field with pam_axis.fields.declare
# ----------------------------------------------------------------------------------------------------------

#: The classes that validate their fields; the walk below must find each of them.
VALIDATED = (
    *(params.Mechanics, params.Muscle, params.Supply, params.Valve, params.Friction, params.Sensors),
    params.Simulation,
    ControllerConfig,
    TrajectorySpec,
    PlantSpec,
    ControllerSpec,
    DynamicsSettings,
)


def _project_dataclasses() -> list[type]:
    """Every dataclass of the project's modules imported so far (these imports load the declaring ones)."""
    found = {}
    for name, module in list(sys.modules.items()):
        if not name.startswith("pam_axis.") or module is None:
            continue
        for _, obj in inspect.getmembers(module, inspect.isclass):
            if dataclasses.is_dataclass(obj) and obj.__module__.startswith("pam_axis."):
                found[f"{obj.__module__}.{obj.__qualname__}"] = obj
    return list(found.values())


def _declares(cls: type) -> bool:
    fields = dataclasses.fields(cls)
    return issubclass(cls, Section | params._Validated) or any(f.metadata for f in fields)


def test_every_field_of_a_validated_class_carries_the_one_declaration() -> None:
    declaring = [cls for cls in _project_dataclasses() if _declares(cls)]
    assert set(VALIDATED) <= set(declaring)
    for cls in declaring:
        for f in dataclasses.fields(cls):
            where = f"{cls.__qualname__}.{f.name}"
            nested = f.default_factory is not dataclasses.MISSING and dataclasses.is_dataclass(
                f.default_factory
            )
            if nested and not f.metadata:
                continue  # a nested concept (PlantParameters.mechanics), validated by its own class
            assert set(f.metadata) == {FIELD}, f"{where}: metadata {dict(f.metadata)} is not one declaration"
            spec = field_spec(f)
            assert isinstance(spec, FieldSpec), where
            assert isinstance(spec.bounds, Bounds) and isinstance(spec.doc, str), where
            if f.default is not dataclasses.MISSING and spec.kind != "table":
                check_field(where, f.default, spec)  # every default is accepted by its own declaration


def test_the_plant_parameters_carry_unit_and_source() -> None:
    for cls in VALIDATED[:7]:
        for f in dataclasses.fields(cls):
            spec = field_spec(f)
            assert spec is not None and spec.unit and spec.source, f"{cls.__name__}.{f.name}"


def test_the_sweep_spec_values_are_declared() -> None:
    assert all(isinstance(s, FieldSpec) for s in sweep_spec.FIELDS.values())
    with pytest.raises(sweep_spec.SpecError, match=r"^seed must be an integer >= 0, got 1\.5$"):
        sweep_spec.parse_spec({"name": "a", "seed": 1.5, "grid": {"carriage_mass_kg": [10.0]}})
    with pytest.raises(sweep_spec.SpecError, match=r"^scenario must be a scenario name or file, got 5$"):
        sweep_spec.parse_spec({"name": "a", "scenario": 5, "grid": {"carriage_mass_kg": [10.0]}})


def test_the_sweep_variations_check_their_values_as_declared_fields() -> None:
    from pam_axis.scenarios.sweeps.variations import VARIATIONS

    assert VARIATIONS["horizon_steps"].spec == FieldSpec(
        "int", Bounds(2, 500), doc=VARIATIONS["horizon_steps"].doc
    )
    assert VARIATIONS["horizon_steps"].check(75.0) == 75
    with pytest.raises(InputError, match=r"^carriage_mass_kg = 0\.0 is out of range: must be in \(0, 500\]$"):
        VARIATIONS["carriage_mass_kg"].check(0.0)
    with pytest.raises(InputError, match=r"^method = 'x' is not one of 'paper', 'rti'$"):
        VARIATIONS["method"].check("x")
