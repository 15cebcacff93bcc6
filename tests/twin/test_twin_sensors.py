"""Sensors: encoder quantisation, seeded pressure noise, offset; what the controller sees."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pam_axis.twin.params import PlantParameters, Sensors
from pam_axis.twin.plant import Twin
from pam_axis.twin.readings import SensorReading
from pam_axis.twin.sensors import SensorModel, quantise


def test_quantise_rounds_to_the_nearest_count() -> None:
    assert quantise(0.123456, 1e-5) == pytest.approx(0.12346, abs=1e-15)
    assert quantise(-0.1234549, 1e-5) == pytest.approx(-0.12345, abs=1e-15)
    assert quantise(0.1234, 0.0) == 0.1234  # exact: no resolution, the value itself


def test_encoder_quantised_to_10_um() -> None:
    twin = Twin()
    with twin:
        twin.reset(0.0123456, 4e5, 4e5)
        reading = twin.sensors()
    assert isinstance(reading, SensorReading)
    counts = reading.z / 1e-5
    assert counts == pytest.approx(round(counts), abs=1e-6)
    assert abs(reading.z - twin.state().z) <= 0.5e-5 + 1e-12
    assert reading.t == twin.time


def test_pressure_noise_is_seeded_and_5_mbar_rms() -> None:
    def readings(seed: int) -> np.ndarray:
        model = SensorModel(Sensors(), seed)
        return np.array(
            [(r.p_left, r.p_right) for r in (model.read(0.0, 0.0, 4e5, 3e5) for _ in range(4000))]
        )

    a, b, c = readings(3), readings(3), readings(4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    noise = a - np.array([4e5, 3e5])
    assert noise.std() == pytest.approx(500.0, rel=0.05)
    assert abs(noise.mean()) < 30.0
    assert abs(np.corrcoef(noise[:, 0], noise[:, 1])[0, 1]) < 0.1


def test_same_seed_same_run() -> None:
    """Two twins with one seed give identical readings along the same run."""
    runs = []
    for _ in range(2):
        twin = Twin(seed=11)
        rows = []
        with twin:
            twin.reset(0.0, 4e5, 4e5)
            for k in range(50):
                twin.step((6.0, 4.0 + 0.01 * k))
                r = twin.sensors()
                rows.append((r.t, r.z, r.p_left, r.p_right))
        runs.append(np.array(rows))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_pressure_offset_event() -> None:
    params = dataclasses.replace(PlantParameters(), sensors=Sensors(pressure_noise=0.0))
    twin = Twin(params)
    with twin:
        twin.reset(0.0, 4e5, 4e5)
        assert twin.sensors().p_left == pytest.approx(4e5)
        twin.set_pressure_sensor_offset(2e4)
        r = twin.sensors()
        assert (r.p_left, r.p_right) == pytest.approx((4.2e5, 4.2e5))
        assert twin.state().p_left == pytest.approx(4e5)  # the plant is unchanged
    with pytest.raises(ValueError, match="finite"):
        twin.set_pressure_sensor_offset(float("nan"))
