"""Online carriage-mass estimate on the control model's own motion, at rest, and under garbage.

The regression against eq. (1), convergence, a payload change detected, frozen at rest, bounded.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pam_axis.control.config import ControllerConfig
from pam_axis.control.mass_estimator import OPTIONS, MassEstimator, _signals, mass_rls_update
from pam_axis.control.model import JR, LA, LEV, MA, MC, NominalModel, drive_torque, mechanics_terms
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


# --- the kernel, one sample at a time, against the estimator written out in matrix form ---------------------


def test_signals_are_the_carriage_terms_of_eq_1() -> None:
    """Gamma' = g and c = g' phi_dot^2 / 2 of the model's J = m_C g + J_0 and k; y = tau + G.

    g, c and G are read off the control model's own eq. (1) terms (J and k at m_C = 1 kg minus at m_C = 0,
    G = -k at m_C = 0 and phi_dot = 0), Gamma' by a central difference.
    """
    th = NominalModel.nominal().theta.copy()
    one, zero = th.copy(), th.copy()
    one[MC], zero[MC] = 1.0, 0.0
    ws = 0.01
    for phi, w, pl, pr in ((0.2, -0.7, 4.2e5, 3.1e5), (-0.35, 1.1, 2.9e5, 5.6e5), (0.0, 0.004, 4e5, 4e5)):
        u = np.empty(5)
        _signals(th, phi, w, pl, pr, ws, u)
        h = 1e-6
        gp, gm = np.empty(5), np.empty(5)
        _signals(th, phi + h, w, pl, pr, ws, gp)
        _signals(th, phi - h, w, pl, pr, ws, gm)
        j1, _, k1, _, _ = mechanics_terms(one, phi, w)
        j0, _, k0, _, _ = mechanics_terms(zero, phi, w)
        assert (gp[0] - gm[0]) / (2 * h) == pytest.approx(j1 - j0, rel=1e-7)  # d Gamma / d phi = g
        assert u[1] == pytest.approx(k1 - k0, rel=1e-12, abs=1e-15)  # c
        grav = -mechanics_terms(zero, phi, 0.0)[2]
        assert u[2] == pytest.approx(drive_torque(th, phi, pl, pr)[0] + grav, rel=1e-12)  # tau + G
        assert u[3] == phi and u[4] == pytest.approx(np.tanh(w / ws), rel=1e-14)


def _reference_step(th, opts, reading, hold, filt, theta, cov, det):
    """One sample of the estimator as the module docstring writes it, with matrices (information form).

    The low-pass F as two first-order stages x += beta (u - x); psi, y at the filter output one sample ago;
    the Kalman update of RLS with forgetting lambda and variance R in its information form,
    (lambda P+)^-1 = P^-1 + psi psi^T / (lambda R), theta+ = theta + P+ psi e / R; the trace bound, the
    projection, and the change detector that opens the mass covariance to its prior.
    """
    opt = {k: opts[OPTIONS.offset[k]] for k in OPTIONS.offset}
    ts, beta, lam, r = opt["sample_time"], opt["filter_gain"], opt["forgetting"], opt["noise_var"]
    phi, w, pl, pr = reading
    t = np.tan(phi)
    lev = th[LEV]
    gamma = lev**2 * (t + t**3 / 3.0)
    cent = 2.0 * lev**2 * (1.0 + t**2) ** 2 * t * w**2
    grav = -mechanics_terms(np.where(np.arange(th.size) == MC, 0.0, th), phi, 0.0)[2]
    u = np.array(
        [gamma, cent, drive_torque(th, phi, pl, pr)[0] + grav, phi, np.tanh(w / opt["velocity_scale"])]
    )
    s1 = (1.0 - beta) * filt[0] + beta * u
    s2 = (1.0 - beta) * filt[1] + beta * s1
    one, two = filt[2], filt[3]
    j0 = th[JR] + th[MA] * th[LA] ** 2
    psi = np.array([(s2[0] - 2 * one[0] + two[0]) / ts**2 - one[1], 1.0, one[4], (s2[3] - two[3]) / (2 * ts)])
    y = one[2] - j0 * (s2[3] - 2 * one[3] + two[3]) / ts**2
    new_filt = np.array([s1, s2, s2, one])
    theta, cov, det = theta.copy(), cov.copy(), det.copy()
    excited = abs(psi[0]) >= opt["excitation"] and abs(psi[3]) >= opt["min_rate"]
    if hold or not excited:
        return False, new_filt, psi, y, theta, cov, det
    e = float(np.clip(y - psi @ theta, -opt["max_error"], opt["max_error"]))
    det[0] += opt["change_gain"] * (e**2 / (r + psi @ cov @ psi) - det[0])
    if det[1] > 0:
        det[1] -= 1
    elif det[0] > opt["change_level"]:
        cov[0, :] = cov[:, 0] = 0.0
        cov[0, 0] = opt["mass_var"]
        det[:] = 0.0, opt["change_holdoff"], det[2] + 1
    cov = np.linalg.inv(np.linalg.inv(cov) + np.outer(psi, psi) / (lam * r)) / lam
    theta = theta + lam * cov @ psi * e / (lam * r)
    if np.trace(cov) > opt["max_cov"]:
        cov *= opt["max_cov"] / np.trace(cov)
    theta[0] = np.clip(theta[0], opt["mass_lo"], opt["mass_hi"])
    return True, new_filt, psi, y, theta, cov, det


@pytest.mark.parametrize(
    "case",
    ["update", "clipped", "change", "holdoff", "holdoff_last", "trace_bound", "projected", "held", "frozen"],
)
def test_kernel_sample_is_the_rls_update_in_matrix_form(case: str) -> None:
    """One sample of ``mass_rls_update`` mid-motion equals :func:`_reference_step`, in every branch.

    ``clipped``: a 0.01 N m error clip; ``change``: the detector's level above its threshold (the mass
    covariance opened); ``holdoff``: the same within the hold-off (counted down, nothing opened),
    ``holdoff_last``: in its last sample;
    ``trace_bound``: a covariance 100 times its prior trace; ``projected``: bounds that cut the mass;
    ``held`` and ``frozen``: no update (a hold, or an excitation level not reached), the filters run on.
    """
    options = {"clipped": {"max_error": 0.01}, "projected": {"bounds": (5.0, 42.99)}}.get(case, {})
    est, rows = _moving_estimator(seconds=0.5, **options)
    th, opts = est.theta, est._opts.copy()
    filt, theta, cov, det = est.filt.copy(), est.params.copy(), est.cov.copy(), est.detector.copy()
    reading = rows[0]
    if case == "change":
        det[0] = 10.0 * opts[OPTIONS.offset["change_level"]]
    if case.startswith("holdoff"):
        det[0], det[1] = 10.0 * opts[OPTIONS.offset["change_level"]], 3.0 if case == "holdoff" else 1.0
    if case == "trace_bound":
        cov *= 100.0
    if case == "frozen":
        opts[OPTIONS.offset["excitation"]] = 1e9
    want = _reference_step(th, opts, reading, case == "held", filt, theta, cov, det)
    row = np.zeros(5)
    got = mass_rls_update(th, opts, *reading, case == "held", filt, theta, cov, det, row)
    assert got is want[0]
    np.testing.assert_allclose(filt, want[1], rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(row, [*want[2], want[3]], rtol=1e-9)
    np.testing.assert_allclose(theta, want[4], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(cov, want[5], rtol=1e-7, atol=1e-9 * np.abs(want[5]).max())
    np.testing.assert_allclose(det, want[6], rtol=1e-9)
    # each case takes the branch it names
    moved = np.abs(want[4] - est.params)
    if case in ("held", "frozen"):
        assert not got and np.all(moved == 0.0)
    else:
        assert got and moved[1] > 0.0
        assert moved[0] > 0.0 or case == "projected"
    if case == "change":
        assert det[2] == est.detector[2] + 1 and det[1] > 0
    if case.startswith("holdoff"):
        assert det[1] == (2.0 if case == "holdoff" else 0.0) and det[2] == est.detector[2]
    if case == "trace_bound":
        assert np.trace(cov) == pytest.approx(opts[OPTIONS.offset["max_cov"]], rel=1e-12)
    if case == "projected":  # held at the bound, which the update without the bound would leave
        free = opts.copy()
        free[OPTIONS.offset["mass_hi"]] = np.inf
        unbounded = _reference_step(th, free, reading, False, est.filt, est.params, est.cov, est.detector)
        assert theta[0] == 42.99 < unbounded[4][0]
    if case == "clipped":
        assert abs(row[4] - row[:4] @ est.params) > 5 * 0.01  # N m: the error is clipped
