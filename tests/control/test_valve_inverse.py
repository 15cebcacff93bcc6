"""Inverse valve characteristic (section IV-B): round trip against the controller's own valve model."""

from __future__ import annotations

import numpy as np
import pytest
from valve_input import valve_input

from pam_axis.control.model import NominalModel
from pam_axis.control.valve_inverse import inverse_valve, valve_voltage


@pytest.fixture(scope="module")
def model() -> NominalModel:
    return NominalModel.nominal()


def _forward(model: NominalModel, voltage: float, p: float) -> float:
    """Compute u = R_L T_0 mdot of the controller's nominal valve at the given voltage and pressure."""
    return valve_input(model.valve, model.params.supply, voltage, p)


def test_round_trip_over_a_grid(model):
    worst = 0.0
    for p in np.linspace(1.1e5, 6.9e5, 30):
        lo, hi = model.input_bounds(p)
        for u in np.linspace(lo, hi, 41)[1:-1]:
            v = valve_voltage(model.theta, u, p)
            assert 0.0 < v < 10.0
            back = _forward(model, v, p)
            worst = max(worst, abs(back - u) / (hi - lo))
            assert back == pytest.approx(u, rel=1e-9, abs=1e-9 * (hi - lo))
    assert worst < 1e-9


def test_direction_deadband_and_saturation(model):
    p = 4.0e5
    lo, hi = model.input_bounds(p)
    v = model.valve
    assert valve_voltage(model.theta, 0.5 * hi, p) > v.closed_voltage + v.overlap
    assert valve_voltage(model.theta, 0.5 * lo, p) < v.closed_voltage - v.overlap
    # beyond the capacity the command saturates at the rails
    # exact: beyond the valve's capacity the voltage is clipped to its end of travel
    assert valve_voltage(model.theta, 2.0 * hi, p) == v.max_voltage
    assert valve_voltage(model.theta, 2.0 * lo, p) == 0.0
    # cannot fill at the supply pressure, cannot vent at the exhaust pressure
    assert valve_voltage(model.theta, 100.0, model.params.supply.supply_pressure) == v.max_voltage
    assert valve_voltage(model.theta, -100.0, model.params.supply.exhaust_pressure) == 0.0
    # monotonic in the commanded flow
    us = np.linspace(lo, hi, 200)
    volts = inverse_valve(model.theta, us, np.full_like(us, p))
    assert np.all(np.diff(volts) >= 0.0)
    assert volts.shape == us.shape
