"""The controller: configuration, velocity estimate, and closed loops on a plant made of the model itself."""

from __future__ import annotations

import math

import numpy as np
import pytest
from valve_input import valve_input

from pam_axis.control.controller import (
    STEP_STATISTICS,
    Controller,
    ControllerConfig,
    StepInfo,
    info_reader,
    sample_outputs,
)
from pam_axis.control.estimator import VelocityEstimator
from pam_axis.control.model import NominalModel, model_acceleration
from pam_axis.control.trajectory import Reference
from pam_axis.control.valve_inverse import valve_voltage
from pam_axis.packed import Layout
from pam_axis.scenarios.outputs.bars import STEADY_BAR_M
from pam_axis.twin.params import PlantParameters
from pam_axis.twin.readings import SensorReading

TS = 0.002


class ModelPlant:
    """A test plant: the eq. (1)-(7) model with TRUE parameters, Euler at 0.25 ms, the true valve (no lag)."""

    def __init__(self, params: PlantParameters, z0: float, resolution: float = 1e-5, tau_u: float = 0.0):
        self.model = NominalModel.from_parameters(params, 1.0)
        self.params = params
        from pam_axis.control.flatness import flat_point

        phi0 = math.atan(z0 / params.mechanics.lever_length)
        self.x = np.array(flat_point(self.model.theta, phi0, 0.0, 0.0, 0.0, 4.0e5, 0.0, tau_u)[:4])
        self.t = 0.0
        self.tau_u = tau_u
        self.resolution = resolution

    def _flow(self, voltage: float, p: float) -> float:
        return valve_input(self.params.valve, self.params.supply, voltage, p)

    def sensors(self) -> SensorReading:
        z = self.params.mechanics.lever_length * math.tan(self.x[0])
        z = round(z / self.resolution) * self.resolution
        return SensorReading(self.t, z, float(self.x[2]), float(self.x[3]))

    def step(self, volts) -> None:
        for _ in range(8):
            u = np.array([self._flow(volts[0], self.x[2]), self._flow(volts[1], self.x[3])])
            self.x = self.model.step(self.x, u, self.tau_u, TS / 8)
        self.t += TS

    @property
    def z(self) -> float:
        return self.params.mechanics.lever_length * math.tan(self.x[0])


def _loop(ctrl: Controller, plant: ModelPlant, duration: float):
    n = round(duration / TS)
    err, pm_err, volts = np.empty(n), np.empty(n), np.empty((n, 2))
    for k in range(n):
        r = plant.sensors()
        if k == 0:
            ctrl.reset(r)
        v = ctrl.step(r)
        rp = ctrl.reference.at(plant.t)
        err[k] = plant.z - rp.z
        pm_err[k] = 0.5 * (plant.x[2] + plant.x[3]) - rp.p_mean
        volts[k] = v
        plant.step(v)
    return err, pm_err, volts


def _stroke(acc: float = 3.0) -> Reference:
    return Reference.plan(
        start_m=-0.33,
        waypoints_m=[0.33],
        dwell_s=1.0,
        max_velocity=0.8,
        max_acceleration=acc,
        max_jerk=30.0,
        mean_pressure=4.0e5,
    )


def test_config_validation():
    for kwargs, match in [
        ({"sample_time": 0.0}, "sample_time"),
        ({"horizon": 1}, "horizon"),
        ({"iterations": 0}, "iterations"),
        ({"observer_gain": 100.0}, "observer_gain"),
        ({"error_scales": (1.0, 1.0, 0.0, 1.0)}, "error_scales"),
        ({"velocity_filter": 0.0}, "velocity_filter"),
        ({"jacobian": "autodiff"}, "jacobian"),
        ({"armijo_sigma": 0.7}, "armijo_sigma"),
    ]:
        with pytest.raises(ValueError, match=match):
            ControllerConfig(**kwargs)
    assert ControllerConfig().prediction_horizon == pytest.approx(0.15)


def test_velocity_estimate_from_the_quantised_encoder():
    """Constant carriage speed through the quantiser.

    The estimate follows phi_dot = (v / l) / (1 + (z / l)^2) and the quantisation noise of the raw difference
    is attenuated.
    """
    lever, v = 0.75, 0.5
    for alpha in (0.3, 0.5):
        est = VelocityEstimator(lever, TS, alpha)
        est.reset(0.0)
        rates, true = [], []
        for k in range(1, 400):
            z = round(v * k * TS / 1e-5) * 1e-5
            rates.append(est.update(z)[1])
            true.append((v / lever) / (1.0 + (v * k * TS / lever) ** 2))
        rates, true = np.array(rates[50:]), np.array(true[50:])
        assert np.abs(rates - true).max() < 0.03 * true.max()
        raw_step = 1e-5 / TS / lever  # one encoder count per sample
        assert np.std(rates - true) < 0.3 * raw_step


def test_predicted_acceleration_removes_the_filter_lag():
    """At constant acceleration the plain low-pass lags by t_s (1 - alpha) / alpha a; given a it does not."""
    lever, acc, alpha = 0.75, 3.0, 0.3
    plain, pred = VelocityEstimator(lever, TS, alpha), VelocityEstimator(lever, TS, alpha)
    plain.reset(0.0)
    pred.reset(0.0)
    for k in range(1, 150):
        t = k * TS
        z = 0.5 * acc * t * t
        phi_dd = (acc / lever) / (1.0 + (z / lever) ** 2) - 2.0 * (z / lever) * ((acc * t / lever) ** 2) / (
            1.0 + (z / lever) ** 2
        ) ** 2
        w_plain = plain.update(z)[1]
        w_pred = pred.update(z, phi_dd)[1]
    z = 0.5 * acc * t * t
    true = (acc * t / lever) / (1.0 + (z / lever) ** 2)
    lag = TS * (1.0 - alpha) / alpha * acc / lever
    assert true - w_plain == pytest.approx(lag + 0.5 * TS * acc / lever, rel=0.2)  # phi_dd drifts with z
    assert abs(true - w_pred) < 0.05 * lag
    with pytest.raises(ValueError):
        VelocityEstimator(lever, TS, 1.5)


def test_the_step_statistics_a_layout_does_not_have_read_zero():
    assert STEP_STATISTICS == ("cost0", "cost1", "eta", "halvings", "fallbacks", "active")
    read = info_reader(Layout([("active", 1), ("other", 2), ("eta", 1), ("cost0", 1)]))
    assert read([3.0, 7.0, 7.0, 0.5, 2.5, 0.0]) == (2.5, 0.0, 0.5, 0.0, 0.0, 3.0)
    read = info_reader(Controller.info_layout)
    assert read([float(i) for i in range(Controller.info_layout.size + 1)]) == (0.0, 1.0, 2.0, 3.0, 4.0, 5.0)


def test_step_before_reset_raises():
    ctrl = Controller(ControllerConfig(horizon=10), _stroke())
    with pytest.raises(RuntimeError, match="reset"):
        ctrl.step(SensorReading(0.0, -0.33, 4e5, 4e5))


def test_tracks_a_stroke_on_the_model_plant_with_valve_error():
    """Nominal mass, true valve 10 % stronger than assumed, an unknown constant torque: tracks within 1 mm."""
    ref = _stroke()
    ctrl = Controller(ControllerConfig(), ref)
    plant = ModelPlant(PlantParameters(), -0.33, tau_u=3.0)
    err, pm_err, volts = _loop(ctrl, plant, ref.duration)
    assert np.abs(err).max() < 1.0e-3
    assert np.abs(err[-100:]).max() < 0.05e-3
    assert np.abs(pm_err).max() < 0.3e5
    assert np.all((volts >= 0.0) & (volts <= 10.0))
    last = ctrl.last
    assert isinstance(last, StepInfo)
    assert last.nmpc_time_s > 0.0 and last.step_time_s >= last.nmpc_time_s
    assert abs(last.tau_u_hat - 3.0) < 0.3  # the observer found the torque
    stats = ctrl.stats
    assert stats["steps"] == err.size
    assert stats["cholesky_fallbacks"] == 0


def test_the_run_is_deterministic():
    ref = _stroke()
    out = []
    for _ in range(2):
        ctrl = Controller(ControllerConfig(horizon=40), ref)
        out.append(_loop(ctrl, ModelPlant(PlantParameters(), -0.33), 0.6)[2])
    np.testing.assert_array_equal(out[0], out[1])


def test_saturation_does_not_destabilise_the_loop():
    """Saturated valves do not destabilise the loop on the model plant.

    43 kg and the most aggressive reference the jerk limit allows (about 4.9 m/s^2): beyond the valves'
    capacity mid-stroke. The projected NMPC saturates the valves, the error stays bounded and the carriage
    settles at rest.
    """
    ref = _stroke(acc=6.0)
    ctrl = Controller(ControllerConfig(), ref)
    plant = ModelPlant(PlantParameters().with_carriage_mass(43.0), -0.33)
    err, _, volts = _loop(ctrl, plant, ref.duration + 2.0)
    saturated = np.mean((volts <= 0.0) | (volts >= 10.0))
    assert saturated > 0.05  # the valves hit their rails
    assert ctrl.stats["active_inputs"] > 0
    assert np.abs(err).max() < 0.02
    late = np.abs(err[-125:]).max()
    assert late < STEADY_BAR_M
    assert late < 0.5 * np.abs(err[-375:-250]).max()  # still settling, not a limit cycle


def test_bad_readings_and_numerical_breakdown():
    ref = _stroke()
    ctrl = Controller(ControllerConfig(horizon=20), ref)
    plant = ModelPlant(PlantParameters(), -0.33)
    ctrl.reset(plant.sensors())
    with pytest.raises(ValueError, match="non-finite sensor reading"):
        ctrl.step(SensorReading(0.0, float("nan"), 4e5, 4e5))
    # a corrupted input sequence (non-finite) is restarted from the flatness inverse, not passed to the valves
    ctrl._u[:] = np.nan
    v = ctrl.step(plant.sensors())
    assert all(math.isfinite(x) and 0.0 <= x <= 10.0 for x in v)
    assert ctrl.stats["restarts"] == 1
    assert np.all(np.isfinite(ctrl.input_sequence))


def test_sample_outputs_are_the_valve_inverse_and_the_model_acceleration():
    th = NominalModel.nominal().theta
    rng = np.random.default_rng(3)
    for ul, ur, pl, pr, phi, w, tau in rng.uniform(
        [-1500, -1500, 1.2e5, 1.2e5, -0.4, -2.0, -20.0], [1500, 1500, 6.8e5, 6.8e5, 0.4, 2.0, 20.0], (20, 7)
    ):
        got = sample_outputs(th, ul, ur, pl, pr, phi, w, tau)
        want = (
            valve_voltage(th, ul, pl),
            valve_voltage(th, ur, pr),
            model_acceleration(th, phi, w, pl, pr, tau),
        )
        assert got == want  # the same compiled formulas: the same bits
