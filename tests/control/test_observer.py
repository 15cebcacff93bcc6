"""Disturbance observer eq. (30)-(35): converges to a step disturbance with the designed time constant."""

from __future__ import annotations

import numpy as np
import pytest

from pam_axis.control.model import NominalModel, mechanics_terms
from pam_axis.control.observer import DisturbanceObserver, pole, static_disturbance

TS = 0.002
SUB = 20  # the "plant": the control model integrated at TS / SUB


@pytest.fixture(scope="module")
def model() -> NominalModel:
    return NominalModel.nominal()


def _run(model, gain, tau_step, t_step=0.05, duration=0.3, phi0=0.0):
    """Control model with a torque step, valves closed (u = 0); observer fed the exact phi, phi_dot, p."""
    from pam_axis.control.flatness import flat_point

    r = flat_point(model.theta, phi0, 0.0, 0.0, 0.0, 4.0e5, 0.0, 0.0)
    x = np.array(r[:4])
    obs = DisturbanceObserver(model.theta, TS, gain)
    obs.reset(*x)
    n = round(duration / TS)
    t = np.arange(n) * TS
    est = np.empty(n)
    for k in range(n):
        est[k] = obs.update(*x)
        tau = tau_step if t[k] >= t_step else 0.0
        for _ in range(SUB):
            x = model.step(x, np.zeros(2), tau, TS / SUB)
    return t, est


@pytest.mark.parametrize("gain", [-500.0, -300.0, -1000.0])
def test_converges_to_a_step_with_the_designed_time_constant(model, gain):
    tau_step, t_step = 10.0, 0.05
    t, est = _run(model, gain, tau_step, t_step)
    time_constant = -1.0 / pole(model.theta, gain, 0.0)
    jj = mechanics_terms(model.theta, 0.0, 0.0)[0]
    assert time_constant == pytest.approx(jj / -gain)
    # before the step: no disturbance to find
    assert np.abs(est[t < t_step]).max() < 1e-6
    # one time constant after the step: 1 - 1/e of the step (the discrete pole 1 + t_s h_1 / J is within 3 %)
    k_tc = np.searchsorted(t, t_step + time_constant)
    frac = np.interp(t_step + time_constant, t, est) / tau_step
    assert frac == pytest.approx(1.0 - np.exp(-1.0), abs=0.05), frac
    # five time constants: converged
    assert abs(est[np.searchsorted(t, t_step + 5 * time_constant)] / tau_step - 1.0) < 0.02
    # afterwards within 1 %: what remains is the sampling of the plant's oscillation (the valves are closed,
    # the
    # model has no damping) by the 2 ms Euler discretisation
    assert np.abs(est[t > t_step + 5 * time_constant] - tau_step).max() < 0.01 * tau_step
    assert est[:k_tc].max() < tau_step  # no overshoot while converging: a first-order error dynamics


def test_error_follows_the_discrete_design(model):
    """e_{k+1} / e_k = 1 + t_s h_1 / J(phi) sample by sample (up to the plant's motion within a sample)."""
    gain, tau_step = -500.0, 10.0
    _, est = _run(model, gain, tau_step, t_step=0.0, duration=0.1)
    err = tau_step - est
    ratio = err[2:30] / err[1:29]
    design = 1.0 + TS * gain / mechanics_terms(model.theta, 0.0, 0.0)[0]
    np.testing.assert_allclose(ratio, design, atol=0.01)


def test_static_initialisation_and_switching_off(model):
    x = np.array([0.2, 0.0, 4.6e5, 3.1e5])
    obs = DisturbanceObserver(model.theta, TS, -500.0)
    obs.reset(*x)
    assert obs.tau_hat == pytest.approx(static_disturbance(model.theta, 0.2, 4.6e5, 3.1e5))
    # at rest with the balancing disturbance the estimate stays put
    for _ in range(50):
        assert obs.update(*x) == pytest.approx(obs.tau_hat, abs=1e-9)
    off = DisturbanceObserver(model.theta, TS, -500.0, enabled=False)
    off.reset(*x)
    assert off.update(*x) == 0.0  # exact: a disabled observer reports 0.0
    with pytest.raises(ValueError, match="negative"):
        DisturbanceObserver(model.theta, TS, 500.0)
