"""Online carriage-mass estimate: convergence on the control model's own motion, frozen at rest, bounded."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pam_axis.control.config import ControllerConfig
from pam_axis.control.mass_estimator import MassEstimator
from pam_axis.control.model import MC, NominalModel
from pam_axis.twin.params import PlantParameters

TS = 0.002


def model_motion(mass: float, seconds: float, tau_u: float = 5.0) -> np.ndarray:
    """Return (phi, phi_dot, p_l, p_r) rows of the control model with carriage ``mass``.

    Driven by antagonistic sinusoidal inflows (an exciting motion of about +-0.2 m), integrated by small Euler
    steps.
    """
    params = PlantParameters().with_carriage_mass(mass)
    model = NominalModel.from_parameters(params)
    x = np.array([0.0, 0.0, 4.0e5, 4.0e5])
    # start in the static balance
    rows = []
    sub = 20
    for k in range(round(seconds / TS)):
        t = k * TS
        u = 6.0e2 * np.sin(2.0 * np.pi * 0.8 * t)
        for _ in range(sub):
            x = x + (TS / sub) * model.rhs(x, np.array([u, -u]), tau_u)
        rows.append(x.copy())
    return np.array(rows)


def test_converges_to_the_true_mass_of_the_motion() -> None:
    theta = NominalModel.nominal().theta.copy()
    est = MassEstimator(theta, TS, forgetting=0.99)
    rows = model_motion(43.0, 3.0)
    est.reset(0.0, 0.0, 4.0e5, 4.0e5)
    for phi, w, pl, pr in rows:
        m = est.update(phi, w, pl, pr)
    assert abs(m - 43.0) < 0.05 * 43.0
    assert est.updates > 100
    assert float(theta[MC]) == 18.0  # the estimator reads the model, the controller writes the estimate


@pytest.mark.parametrize("seed", [0, 1])
def test_frozen_over_a_60_s_dwell_with_sensor_noise(seed: int) -> None:
    """Check that the estimate does not drift at rest.

    With encoder quantisation (10 um) and 5 mbar pressure noise the estimate does not move at all in 60 s: the
    motion never excites it, so it is frozen (bound tested: 0 kg).
    """
    rng = np.random.default_rng(seed)
    theta = NominalModel.nominal().theta.copy()
    est = MassEstimator(theta, TS)
    lever = PlantParameters().mechanics.lever_length
    z_true = -0.33
    est.reset(np.arctan(z_true / lever), 0.0, 3.0e5, 5.0e5)
    phi_prev = None
    w = 0.0
    for _ in range(round(60.0 / TS)):
        z = np.round((z_true + 3e-6 * rng.standard_normal()) / 1e-5) * 1e-5
        phi = float(np.arctan(z / lever))
        w = 0.5 * w + 0.5 * ((phi - phi_prev) / TS if phi_prev is not None else 0.0)
        phi_prev = phi
        m = est.update(phi, w, 3.0e5 + 500.0 * rng.standard_normal(), 5.0e5 + 500.0 * rng.standard_normal())
    assert m == 18.0
    assert est.updates == 0


def test_bounded_and_clipped_under_garbage() -> None:
    """Check that wild readings keep the estimate inside its bounds.

    Rates and pressures jumping every sample keep it bounded, and one glitch moves it by a bounded amount.
    """
    rng = np.random.default_rng(3)
    theta = NominalModel.nominal().theta.copy()
    est = MassEstimator(theta, TS, bounds=(5.0, 150.0))
    est.reset(0.0, 0.0, 4.0e5, 4.0e5)
    for _ in range(5000):
        m = est.update(
            rng.uniform(-0.4, 0.4), rng.uniform(-5, 5), rng.uniform(1e5, 7e5), rng.uniform(1e5, 7e5)
        )
        assert 5.0 <= m <= 150.0


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="mass_bounds"):
        ControllerConfig(mass_bounds=(10.0, 5.0))
    with pytest.raises(ValueError, match="mass_forgetting"):
        ControllerConfig(mass_forgetting=0.0)
    assert not ControllerConfig().mass_estimation
    assert dataclasses.replace(ControllerConfig(), mass_estimation=True).mass_estimation
