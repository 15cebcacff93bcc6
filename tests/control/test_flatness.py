"""Flatness inverse eq. (24)-(29): x_d, u_d from the flat outputs satisfy the model and, replayed, track."""

from __future__ import annotations

import numpy as np
import pytest

from pam_axis.control.flatness import REF_COLUMNS, flat_inverse, flat_point
from pam_axis.control.model import NominalModel
from pam_axis.control.trajectory import Reference

TS = 0.002


@pytest.fixture(scope="module")
def model() -> NominalModel:
    return NominalModel.nominal()


@pytest.fixture(scope="module")
def stroke() -> Reference:
    return Reference.plan(
        start_m=-0.33,
        waypoints_m=[0.33],
        dwell_s=0.3,
        max_velocity=0.8,
        max_acceleration=3.0,
        max_jerk=30.0,
        mean_pressure=4.0e5,
    )


def test_desired_state_satisfies_the_model(model, stroke):
    """rhs(x_d, u_d) gives phi_dd of the reference, p_l + p_r = 2 p_M and p_l_dot + p_r_dot = 2 p_M_dot."""
    t = np.linspace(0.0, stroke.duration, 301)
    s = stroke.sample(t)
    for tau_u in (0.0, 7.5):
        xd, ud = flat_inverse(model.theta, s, tau_u)
        for i in range(0, t.size, 10):
            f = model.rhs(xd[i], ud[i], tau_u)
            assert xd[i, 0] == s["phi"][i] and xd[i, 1] == s["phi_dot"][i]  # exact: the flat outputs, copied
            assert f[1] == pytest.approx(s["phi_ddot"][i], abs=1e-9)
            assert 0.5 * (xd[i, 2] + xd[i, 3]) == pytest.approx(s["p_mean"][i], rel=1e-12)
            assert 0.5 * (f[2] + f[3]) == pytest.approx(s["p_mean_dot"][i], abs=1e-6)


def test_desired_pressure_rates_are_consistent_with_the_jerk(model, stroke):
    """The desired pressures' time derivative (central differences) equals the rates the inputs produce."""
    h = 1e-5
    for t in np.linspace(0.05, stroke.duration - 0.3, 23):
        s = stroke.sample(np.array([t - h, t, t + h]))
        if s["z_dddot"][0] != s["z_dddot"][2]:
            continue  # a jerk switch of the jerk-limited profile between t - h and t + h
        xd, ud = flat_inverse(model.theta, s, 3.0)
        rate_fd = (xd[2, 2:] - xd[0, 2:]) / (2 * h)
        f = model.rhs(xd[1], ud[1], 3.0)
        np.testing.assert_allclose(f[2:], rate_fd, rtol=1e-4, atol=5.0)


def test_scalar_and_vectorised_agree(model, stroke):
    t = np.linspace(0.0, stroke.duration, 17)
    s = stroke.sample(t)
    xd, ud = flat_inverse(model.theta, s, -4.0)
    for i in range(t.size):
        r = flat_point(model.theta, *(s[c][i] for c in REF_COLUMNS), -4.0)
        # exact: the vectorised form calls the same compiled flat_point per row
        np.testing.assert_array_equal(np.array(r), np.concatenate([xd[i], ud[i]]))
    with pytest.raises(ValueError, match="lack"):
        flat_inverse(model.theta, {"phi": t})


def _replay(model, xd, ud, tau_plant, ts):
    """Explicit Euler (the control model) at ts, or RK4 with u held over each step when ts is fine."""
    x = xd[0].copy()
    out = [x.copy()]
    for i in range(ud.shape[0] - 1):
        x = model.step(x, ud[i], tau_plant, ts)
        out.append(x.copy())
    return np.array(out)


def _replay_rk4(model, ud_half, tau_plant, x0, h):
    """RK4 at step h with u_d evaluated at the stage times (``ud_half`` sampled every h / 2)."""
    x = x0.copy()
    out = [x.copy()]
    for i in range(0, ud_half.shape[0] - 2, 2):
        k1 = model.rhs(x, ud_half[i], tau_plant)
        k2 = model.rhs(x + 0.5 * h * k1, ud_half[i + 1], tau_plant)
        k3 = model.rhs(x + 0.5 * h * k2, ud_half[i + 1], tau_plant)
        k4 = model.rhs(x + h * k3, ud_half[i + 2], tau_plant)
        x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(x.copy())
    return np.array(out)


def test_replay_on_the_continuous_model_converges_to_the_reference(model, stroke):
    """The continuous model driven by u_d (RK4, u_d at the stage times) converges onto the reference.

    u_d contains phi_dddot, which jumps at the jerk switches of the profile, so the integration is first order
    there; away from that the inverse is exact (the tests above).
    """
    errors = []
    lever = model.params.mechanics.lever_length
    for h in (5e-4, 1.25e-4):
        t = np.arange(0.0, stroke.duration, 0.5 * h)
        s = stroke.sample(t)
        xd, ud = flat_inverse(model.theta, s, 5.0)
        x = _replay_rk4(model, ud, 5.0, xd[0], h)
        n = x.shape[0]
        errors.append(np.abs(lever * np.tan(x[:, 0]) - s["z"][: 2 * n : 2]).max())
        assert np.abs(x[:, 2:] - xd[: 2 * n : 2, 2:]).max() < 0.01e5
    assert errors[1] < 0.1e-3
    assert errors[1] < errors[0] / 2.5


@pytest.mark.parametrize("tau_u", [0.0, 8.0])
def test_replaying_u_d_open_loop_tracks_the_reference(model, stroke, tau_u):
    """u_d replayed open loop on the Euler control model follows the stroke (with the disturbance known)."""
    t = np.arange(0.0, stroke.duration, TS)
    s = stroke.sample(t)
    xd, ud = flat_inverse(model.theta, s, tau_u)
    x = _replay(model, xd, ud, tau_u, TS)
    lever = model.params.mechanics.lever_length
    z_err = lever * np.tan(x[:, 0]) - s["z"]
    p_err = 0.5 * (x[:, 2] + x[:, 3]) - s["p_mean"]
    # the explicit-Euler map at 2 ms lags the continuous flow by O(t_s): about ts / 2 * phi_dot_max * l = 1 mm
    # mid-stroke, vanishing again at rest
    # the explicit-Euler map at 2 ms departs from the continuous flow by O(t_s); open loop (no damping in the
    # model, pressures integrate u) the departure persists: about 2 mm over a 0.66 m stroke
    assert np.abs(z_err).max() < 2.5e-3
    assert np.abs(p_err).max() < 0.008e5  # measured 0.0029 bar (0.0026 with tau_U = 8 N m)
    if tau_u:
        # ignoring the disturbance in the inverse would leave a clearly larger error: tau_U earns its place
        xd0, ud0 = flat_inverse(model.theta, s, 0.0)
        x0 = _replay(model, xd0, ud0, tau_u, TS)
        z_err0 = lever * np.tan(x0[:, 0]) - s["z"]
        assert np.abs(z_err0).max() > 5 * np.abs(z_err).max()
