"""The one validator: range text, messages naming the value and the accepted range, the callers using it."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from pam_axis.control.config import ControllerConfig, file_keys
from pam_axis.errors import InputError
from pam_axis.scenarios.schema.scenario import ControllerSpec
from pam_axis.scenarios.sweeps.variations import VARIATIONS
from pam_axis.validation import Bounds, check_choice, check_flag, check_number, range_text


@pytest.mark.parametrize(
    ("bounds", "text"),
    [
        (Bounds(0.0, 500.0, lo_open=True, unit="kg"), "in (0, 500] kg"),
        (Bounds(0.0, unit="s"), ">= 0 s"),
        (Bounds(0.0, lo_open=True, unit="1"), "> 0"),
        (Bounds(hi=0.0, hi_open=True, unit="N m s"), "< 0 N m s"),
        (Bounds(1e5, 7e5, unit="Pa", note="1..7 bar"), "in [100000, 700000] Pa (1..7 bar)"),
        (Bounds(choices=("a", "b")), "one of 'a', 'b'"),
        (Bounds(), "any finite value"),
    ],
)
def test_range_text(bounds: Bounds, text: str) -> None:
    assert range_text(bounds) == bounds.text() == text


def test_messages_name_the_value_and_the_range() -> None:
    kg = Bounds(0.0, 500.0, lo_open=True, unit="kg")
    with pytest.raises(InputError, match=r"^m = 0\.0 kg is out of range: must be in \(0, 500\] kg$"):
        check_number("m", 0, kg, show_unit=True)
    with pytest.raises(InputError, match=r"^m_kg = 501\.0 is out of range: must be in \(0, 500\] kg$"):
        check_number("m_kg", 501.0, kg)
    with pytest.raises(InputError, match=r"^m must be finite and in \(0, 500\] kg, got nan$"):
        check_number("m", math.nan, kg)
    with pytest.raises(InputError, match=r"^m must be a number in \(0, 500\] kg, got '3'$"):
        check_number("m", "3", kg)
    with pytest.raises(InputError, match=r"^n must be an integer >= 1, got 2\.5$"):
        check_number("n", 2.5, Bounds(1), integer=True)
    with pytest.raises(InputError, match=r"^n must be an integer >= 1, got True$"):
        check_number("n", True, Bounds(1), integer=True)
    with pytest.raises(
        InputError, match=r"^z = 0\.5 m is outside the workspace: must be in \[-0\.3, 0\.3\] m$"
    ):
        check_number("z", 0.5, Bounds(-0.3, 0.3, unit="m"), show_unit=True, outside="outside the workspace")
    with pytest.raises(InputError, match=r"^f = 'c' is not one of 'a', 'b'$"):
        check_choice("f", "c", ("a", "b"))
    with pytest.raises(InputError, match=r"^o must be true or false, got 1$"):
        check_flag("o", 1)


def test_values_are_normalised() -> None:
    assert check_number("n", np.int64(3), Bounds(1), integer=True) == 3
    assert check_number("n", 75.0, Bounds(1), integer=True, whole_floats=True) == 75
    assert type(check_number("x", 2, Bounds())) is float
    assert check_number("x", np.float32(0.5), Bounds(0.0, 1.0)) == 0.5


def test_controller_settings_are_declared_once() -> None:
    """The scenario keys and the sweep variations of the controller come from ControllerConfig."""
    keys = {k.key: k for k in file_keys()}
    # every [controller] key but ``model`` (the nominal model's parameter file, not a setting)
    assert list(keys) == [f.name for f in dataclasses.fields(ControllerSpec) if f.name != "model"]
    spec = ControllerSpec()
    assert spec.model is None
    cfg = ControllerConfig.from_file_keys({k: v for k, v in dataclasses.asdict(spec).items() if k != "model"})
    assert cfg == ControllerConfig()
    for k in keys.values():
        assert getattr(spec, k.key) == getattr(ControllerConfig(), k.name)
    controller_variations = [v for v in VARIATIONS.values() if v.target == "controller"]
    assert [v.name for v in controller_variations] == [
        "observer",
        "observer_gain_n_m_s",
        "horizon_steps",
        "method",
        "mass_estimation",
    ]
    for v in controller_variations:
        assert (v.lo, v.hi) == (keys[v.name].bounds.lo, keys[v.name].bounds.hi)
    with pytest.raises(InputError, match=r"ControllerConfig\.horizon = 1 is out of range: must be >= 2"):
        ControllerConfig(horizon=1)
