"""Online carriage-mass estimate on the control model's own motion, at rest, and under garbage.

The regression against eq. (1), convergence, a payload change detected, frozen at rest, bounded.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pam_axis.control.config import ControllerConfig
from pam_axis.control.mass_estimator import MassEstimator
from pam_axis.control.model import MC, NominalModel
from pam_axis.twin.params import PlantParameters

TS = 0.002


#: (carriage mass kg, amplitude of the antagonistic inflows Pa m^3/s): about the same stroke for each.
HEAVY = (43.0, 100.0)
LIGHT = (18.0, 12.0)


def model_motion(segments: tuple[tuple[float, float], ...], seconds: float, tau_u: float = 5.0) -> np.ndarray:
    """Return (phi, phi_dot, p_l, p_r) rows of the control model, driven segment by segment.

    Each segment (carriage mass, inflow amplitude) holds for an equal share of the time; antagonistic
    sinusoidal inflows at 0.8 Hz keep the carriage within z = -0.26..+0.21 m, |phi_dot| < 1.2 rad/s and the
    pressures within 2.7..5.7 bar. Integrated by small Euler steps.
    """
    models = [
        (amp, NominalModel.from_parameters(PlantParameters().with_carriage_mass(mass)))
        for mass, amp in segments
    ]
    x = np.array([0.0, 0.0, 4.0e5, 4.0e5])
    rows = []
    sub = 20
    n = round(seconds / TS)
    for k in range(n):
        amp, model = models[k * len(models) // n]
        u = amp * np.sin(2.0 * np.pi * 0.8 * k * TS)
        for _ in range(sub):
            x = x + (TS / sub) * model.rhs(x, np.array([u, -u]), tau_u)
        rows.append(x.copy())
    rows = np.array(rows)
    assert np.all(np.abs(rows[:, 0]) < 0.35) and np.all((rows[:, 2:] > 2.5e5) & (rows[:, 2:] < 6e5))
    return rows


def test_regression_is_eq_1_on_the_control_models_own_motion() -> None:
    """The filtered torque balance y = psi^T theta holds with the model's own m_C and tau_U.

    (Once the filters have forgotten the start, which is not a rest of the model: tau_U = 5 N m pushes.)
    """
    rows = model_motion((HEAVY,), 3.0, tau_u=5.0)
    est = MassEstimator(NominalModel.nominal().theta.copy(), TS, excitation=np.inf)
    est.reset(0.0, 0.0, 4.0e5, 4.0e5)
    residual, y = [], []
    for phi, w, pl, pr in rows:
        est.update(phi, w, pl, pr)
        y.append(est.row[-1])
        residual.append(est.row[-1] - est.psi @ np.array([43.0, 5.0, 0.0, 0.0]))
    after = np.arange(len(rows)) * TS >= 0.1
    assert np.max(np.abs(y)) > 50.0  # N m: an exciting motion
    assert np.max(np.abs(np.array(residual)[after])) < 0.1  # N m (measured: 0.045)
    assert est.updates == 0


def test_converges_to_the_true_mass_of_the_motion() -> None:
    theta = NominalModel.nominal().theta.copy()
    est = MassEstimator(theta, TS)
    rows = model_motion((HEAVY,), 3.0)
    est.reset(0.0, 0.0, 4.0e5, 4.0e5)
    for phi, w, pl, pr in rows:
        m = est.update(phi, w, pl, pr)
    assert abs(m - 43.0) < 0.005 * 43.0  # measured: 0.003 %
    assert abs(est.params[1] - 5.0) < 0.1  # d_0 = tau_U
    assert est.updates > 100
    assert float(theta[MC]) == 18.0  # the estimator reads the model, the controller writes the estimate


def test_inertia_term_reads_the_encoder_not_the_rate_estimate() -> None:
    """A rate estimate 10 % off (the controller's is model-predicted) moves the estimate by < 0.5 %."""
    rows = model_motion((HEAVY,), 3.0)
    est = MassEstimator(NominalModel.nominal().theta.copy(), TS)
    est.reset(0.0, 0.0, 4.0e5, 4.0e5)
    for phi, w, pl, pr in rows:
        m = est.update(phi, 1.1 * w, pl, pr)
    assert abs(m - 43.0) < 0.005 * 43.0  # measured: 0.18 %


@pytest.mark.parametrize("change_level", [3.0, np.inf])
def test_payload_change_in_motion_is_detected(change_level: float) -> None:
    """18 -> 43 kg in the middle of the motion: the detector opens the mass covariance again.

    Within 5 % of 43 kg 0.3 s after the change with the detector (measured: 0.23 s); without it
    (``change_level`` = inf) the long memory of the forgetting takes more than a second (measured: 1.11 s).
    """
    rows = model_motion((LIGHT, HEAVY), 6.0)
    t = np.arange(len(rows)) * TS
    est = MassEstimator(NominalModel.nominal().theta.copy(), TS, change_level=change_level)
    est.reset(0.0, 0.0, 4.0e5, 4.0e5)
    m = np.empty(len(rows))
    before = 0
    for k, (phi, w, pl, pr) in enumerate(rows):
        m[k] = est.update(phi, w, pl, pr)
        if t[k] < 3.0:
            before = est.changes
    assert abs(m[t < 3.0][-1] - 18.0) < 0.005 * 18.0
    converged = bool(np.all(np.abs(m[t >= 3.3] - 43.0) <= 0.05 * 43.0))
    if np.isfinite(change_level):
        assert converged and est.changes > before
    else:
        assert not converged and est.changes == 0
        assert abs(m[-1] - 43.0) < 0.05 * 43.0


@pytest.mark.parametrize(("seed", "min_rate"), [(0, 0.001), (1, 0.001), (0, 0.0)])
def test_frozen_over_a_60_s_dwell_with_sensor_noise(seed: int, min_rate: float) -> None:
    """Check that the estimate does not drift at rest.

    With encoder quantisation (10 um, the reading flickers between two counts) and 5 mbar pressure noise the
    estimate does not move at all in 60 s: the motion never excites it, so it is frozen (bound tested: 0 kg).
    A flickering count alone makes the filtered second derivative |psi_0| exceed the excitation level: without
    the filtered-rate condition (``min_rate`` = 0) the estimate would follow the noise.
    """
    rng = np.random.default_rng(seed)
    theta = NominalModel.nominal().theta.copy()
    est = MassEstimator(theta, TS, min_rate=min_rate)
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
    if min_rate > 0.0:
        assert m == 18.0
        assert est.updates == 0
    else:
        assert est.updates > 1000 and abs(m - 18.0) > 1.0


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


def _moving_estimator(seconds: float = 1.0, **options) -> tuple[MassEstimator, np.ndarray]:
    """Return an estimator that has followed ``seconds`` of the 43 kg motion, and the rows that come next."""
    rows = model_motion((HEAVY,), seconds + 0.2)
    est = MassEstimator(NominalModel.nominal().theta.copy(), TS, **options)
    est.reset(0.0, 0.0, 4.0e5, 4.0e5)
    n = round(seconds / TS)
    for phi, w, pl, pr in rows[:n]:
        est.update(phi, w, pl, pr)
    assert est.updates > 100
    return est, rows[n:]


def test_a_glitch_moves_the_estimate_by_the_clipped_error_only() -> None:
    """One encoder reading 5 mrad off mid-motion: the update is that of an error clipped to ``max_error``.

    The same estimator without the clip (``max_error`` = inf) moves by the unclipped error; the step of the
    clipped one is that step scaled by max_error / |e| (the Kalman gain is the same: it does not depend on e).
    The change detector is off in both, so that the covariance does not depend on e either, and the bounds
    are wide, so that the projection does not cut the unclipped step.
    """
    options = {"change_level": np.inf, "bounds": (1.0, 1.0e4)}
    clipped, rows = _moving_estimator(max_error=60.0, **options)
    free, _ = _moving_estimator(max_error=np.inf, **options)
    phi, w, pl, pr = rows[0]
    before = clipped.params.copy()
    m_clipped = clipped.update(phi + 5e-3, w, pl, pr)
    m_free = free.update(phi + 5e-3, w, pl, pr)
    e = clipped.row[-1] - clipped.psi @ before
    assert abs(e) > 10 * 60.0  # N m: the glitch is far beyond the clip
    step_free = m_free - before[0]
    assert abs(step_free) > 1.0  # kg: unclipped, one glitch moves the estimate by kilograms
    assert m_clipped - before[0] == pytest.approx(step_free * 60.0 / abs(e), rel=1e-9)


def test_an_encoder_glitch_holds_the_update_for_hold_time() -> None:
    """A rate step beyond ``max_rate_step``: no update for ``hold_time`` (50 samples), then updates again."""
    est, rows = _moving_estimator(hold_time=0.1)
    mass, updates = est.mass, est.updates
    phi, w, pl, pr = rows[0]
    est.update(phi, w + 1.0, pl, pr)  # the rate jumps by 1 rad/s in one sample
    assert est.holds == 1
    for phi, w, pl, pr in rows[1:50]:
        est.update(phi, w, pl, pr)
    assert est.updates == updates and est.mass == mass  # held: neither an update nor a move
    for phi, w, pl, pr in rows[50:60]:
        est.update(phi, w, pl, pr)
    assert est.updates == updates + 9 and est.mass != mass  # the hold ends at rows[51]: 9 updates
    assert est.holds == 2  # the jump back from the glitch was implausible too


@pytest.mark.parametrize("side", [2, 3])
def test_a_frozen_pressure_sensor_holds_the_update(side: int) -> None:
    """A pressure reading repeated exactly (5 mbar noise never repeats) holds the update while it lasts."""
    est, rows = _moving_estimator(hold_time=0.02)
    est.update(*rows[0])
    updates, mass = est.updates, est.mass
    for row in rows[1:40]:
        stuck = row.copy()
        stuck[side] = rows[0, side]  # the left (2) or right (3) sensor stuck at its last reading
        est.update(*stuck)
    assert est.updates == updates and est.mass == mass and est.holds == 39
    for phi, w, pl, pr in rows[40:49]:  # readings again: held for hold_time (10 samples) from the last repeat
        est.update(phi, w, pl, pr)
    assert est.updates == updates
    for phi, w, pl, pr in rows[49:60]:
        est.update(phi, w, pl, pr)
    assert est.updates == updates + 11  # every one of them: the motion excites the estimate
