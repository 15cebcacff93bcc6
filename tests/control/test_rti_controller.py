"""The RTI controller (method = "rti") and the online mass estimate in the closed loop.

Fast: configuration, dispatch, one RTI sample against its own QP. Slow: the nominal scenario at the peer's
level, the 43 kg carriage (either method), the payload step and the sensor faults with the mass estimate.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pam_axis.control.config import ControllerConfig
from pam_axis.control.controller import Controller
from pam_axis.control.methods import make_controller
from pam_axis.control.rti.controller import RtiController
from pam_axis.control.rti.kernel import (
    INFO,
    INFO_ACTIVE,
    INFO_COST0,
    INFO_COST1,
    INFO_ETA,
    INFO_QP_ITER,
    INFO_QP_STATUS,
    INFO_SIZE,
    RtiArrays,
    RtiWorkspace,
    _shapes,
)
from pam_axis.control.rti.qp import QP_OK
from pam_axis.scenarios.closed_loop.runner import build_reference, run_scenario
from pam_axis.scenarios.schema.scenario import ScenarioError, load_builtin, loads_scenario
from pam_axis.scenarios.sweeps.variations import VARIATIONS
from pam_axis.twin.readings import SensorReading


@pytest.fixture(scope="module")
def reference():
    return build_reference(load_builtin("nominal").with_overrides(duration_s=2.0))


def test_method_picks_the_controller(reference) -> None:
    assert type(make_controller(ControllerConfig(horizon=10), reference)) is Controller
    assert isinstance(make_controller(ControllerConfig(horizon=10, method="rti"), reference), RtiController)
    with pytest.raises(ValueError, match="method"):
        ControllerConfig(method="ipopt")
    with pytest.raises(ValueError, match="rti_state_weights"):
        ControllerConfig(rti_state_weights=(1.0, 1.0, 0.0, 1.0))


def test_method_is_a_scenario_key_and_a_sweep_variation() -> None:
    sc = loads_scenario('name = "x"\n[controller]\nmethod = "rti"\nmass_estimation = true\n')
    assert sc.controller.method == "rti" and sc.controller.mass_estimation
    with pytest.raises(ScenarioError, match="method"):
        loads_scenario('name = "x"\n[controller]\nmethod = "fast"\n')
    assert VARIATIONS["method"].check("rti") == "rti"
    with pytest.raises(ValueError, match="method"):
        VARIATIONS["method"].check("fast")
    assert VARIATIONS["mass_estimation"].check(True) is True


def test_one_sample_solves_its_qp_and_lowers_the_stage_cost(reference) -> None:
    """From a state off the reference, the Gauss-Newton step lowers the (linearised) stage cost."""
    cfg = ControllerConfig(method="rti")
    ctrl = RtiController(cfg, reference)
    k = 300  # accelerating
    x0 = ctrl._xd0[k] + np.array([2e-3, 0.02, 0.1e5, -0.1e5])
    u = ctrl._ud0[k : k + cfg.horizon].copy()
    info = np.zeros(INFO_SIZE)
    out = np.zeros(2)
    ctrl._u_prev[:] = u[0]
    ctrl._rti(x0, 0.0, k, u, RtiWorkspace(cfg.horizon), info, out)
    assert info[INFO_QP_STATUS] == QP_OK
    assert info[INFO_COST1] < 0.5 * info[INFO_COST0]
    assert np.all(np.isfinite(u)) and np.all(np.isfinite(out))


def _dense_rti_solution(ctrl, x0, u_in, u_prev, ws, k):
    """Write the RTI step's QP out densely and solve it by bounded linear least squares.

    The kernel's stated cost (module docstring of :mod:`pam_axis.control.rti.kernel`) linearised along the
    prediction of the clipped guess: the states by finite differences of the model's Euler step, the inputs'
    bounds, the reference x_d, u_d taken from the step's workspace. Returns (inputs, cost before, cost after).
    """
    from scipy.optimize import lsq_linear

    cfg, model = ctrl.config, ctrl.model
    m, ts, us = cfg.horizon, cfg.sample_time, cfg.input_scale
    wx, wu, wr = np.asarray(cfg.rti_state_weights), cfg.rti_input_weight, cfg.rti_rate_weight
    xd, ud, lo, hi = ws.xd, ws.ud, ws.lo, ws.hi
    ubar = np.clip(u_in, lo, hi)
    xbar = [np.asarray(x0, float)]
    for i in range(m):
        xbar.append(model.step(xbar[i], ubar[i], 0.0, ts))
    # sensitivities dx_i / du_j, by central differences of the Euler map along (xbar, ubar)
    hx, hu = np.array([1e-6, 1e-5, 1.0, 1.0]), 1e-3 * us

    def step(i, dx, du):
        return model.step(xbar[i] + dx, ubar[i] + du, 0.0, ts)

    jac_a, jac_b, no_x, no_u = [], [], np.zeros(4), np.zeros(2)
    for i in range(m):
        jac_a.append(
            np.column_stack(
                [
                    (step(i, h * e, no_u) - step(i, -h * e, no_u)) / (2 * h)
                    for h, e in zip(hx, np.eye(4), strict=True)
                ]
            )
        )
        jac_b.append(
            np.column_stack([(step(i, no_x, hu * e) - step(i, no_x, -hu * e)) / (2 * hu) for e in np.eye(2)])
        )
    sens = np.zeros((m + 1, 4, 2 * m))
    for i in range(m):
        sens[i + 1] = jac_a[i] @ sens[i]
        sens[i + 1][:, 2 * i : 2 * i + 2] += jac_b[i]
    rows, rhs = [], []
    for i in range(1, m + 1):  # 0.5 |W_x (x_i - x_d,i)|^2
        rows.append(wx[:, None] * sens[i])
        rhs.append(-wx * (xbar[i] - xd[i]))
    for i in range(m):  # 0.5 |w_u (u_i - u_d,i) / u_s|^2 + 0.5 |w_r (u_i - u_i-1) / u_s|^2
        sel = np.zeros((2, 2 * m))
        sel[:, 2 * i : 2 * i + 2] = np.eye(2)
        rows.append(wu / us * sel)
        rhs.append(-wu / us * (ubar[i] - ud[i]))
        before = np.zeros((2, 2 * m))
        if i > 0:
            before[:, 2 * i - 2 : 2 * i] = np.eye(2)
        rows.append(wr / us * (sel - before))
        rhs.append(-wr / us * (ubar[i] - (u_prev if i == 0 else ubar[i - 1])))
    mat, vec = np.vstack(rows), np.concatenate(rhs)
    sol = lsq_linear(mat, vec, bounds=((lo - ubar).ravel(), (hi - ubar).ravel()), method="bvls", tol=1e-14)
    return ubar + sol.x.reshape(m, 2), 0.5 * vec @ vec, 0.5 * np.sum((mat @ sol.x - vec) ** 2)


@pytest.mark.parametrize(
    ("offset", "bounds_active"),
    [((2e-3, 0.02, 0.1e5, -0.1e5), False), ((0.0, 0.0, 0.8e5, -0.8e5), True)],
)
def test_one_sample_is_the_dense_solve_of_its_stated_cost(reference, offset, bounds_active) -> None:
    """An RTI sample on a short horizon equals an independent dense solve of the QP of its stated cost.

    Off the reference while accelerating, with the previous input away from the guess (the rate term pulls):
    the applied input, the shifted sequence and the two costs; once unconstrained, once with inputs on the
    valves' bounds.
    """
    cfg = ControllerConfig(method="rti", horizon=8)
    ctrl = RtiController(cfg, reference)
    k = 300
    x0 = ctrl._xd0[k] + np.array(offset)
    u_in = ctrl._ud0[k : k + cfg.horizon].copy()
    u_prev = u_in[0] + np.array([0.3, -0.2]) * cfg.input_scale
    ctrl._u_prev[:] = u_prev
    ws, info, out, u = RtiWorkspace(cfg.horizon), np.zeros(INFO_SIZE), np.zeros(2), u_in.copy()
    ctrl._rti(x0, 0.0, k, u, ws, info, out)
    assert info[INFO_QP_STATUS] == QP_OK
    want, cost0, cost1 = _dense_rti_solution(ctrl, x0, u_in, u_prev, ws, k)
    on_bound = np.isclose(want, ws.lo, rtol=0, atol=1e-9 * cfg.input_scale) | np.isclose(
        want, ws.hi, rtol=0, atol=1e-9 * cfg.input_scale
    )
    assert bool(on_bound.any()) == bounds_active
    tol = 1e-5 * cfg.input_scale
    np.testing.assert_allclose(out, want[0], rtol=0, atol=tol)
    np.testing.assert_allclose(u[:-1], want[1:], rtol=0, atol=tol)
    assert info[INFO_COST0] == pytest.approx(cost0, rel=1e-6)
    assert info[INFO_COST1] == pytest.approx(cost1, rel=1e-4, abs=1e-9 * cost0)


@pytest.mark.parametrize("horizon", [1, 8, 75])
def test_the_workspace_views_tile_its_buffer_in_the_declared_shapes(horizon) -> None:
    """The kernel's views (:func:`_views`) are the declared shapes, one after the other, filling the buffer.

    The buffer is sized from the declared shapes and the kernel slices it on its own: a field it slices
    with another length than declared would overlap its neighbour or run past the end.
    """
    ws = RtiWorkspace(horizon)
    base = ws.buffer.ctypes.data
    offset = 0
    for name, shape in zip(RtiArrays._fields, _shapes(horizon), strict=True):
        view = getattr(ws, name)
        assert view.shape == shape, name
        assert np.shares_memory(view, ws.buffer), name
        assert (view.ctypes.data - base) // ws.buffer.itemsize == offset, name
        offset += view.size
    assert offset == ws.buffer.size


def test_a_sample_reports_the_rti_statistics_through_its_own_info_layout(reference) -> None:
    """StepInfo reads the RTI's own info entries; the paper NMPC's halvings and fallbacks read 0."""
    ctrl = RtiController(ControllerConfig(method="rti"), reference)
    assert ctrl.info_layout is INFO and ctrl._info.shape == (INFO_SIZE,)
    z0 = float(reference.sample(np.array([0.0]))["z"][0])
    ctrl.reset(SensorReading(0.0, z0, 4.0e5, 4.0e5))
    # pressures 0.8 bar off the reference: the step drives inputs onto the valve bounds
    seen = []
    for k in range(3):
        ctrl.step(SensorReading(k * 0.002, z0, 4.8e5, 3.2e5))
        info, last = ctrl._info, ctrl.last
        assert (last.cost_before, last.cost_after, last.eta) == (
            info[INFO_COST0],
            info[INFO_COST1],
            info[INFO_ETA],
        )
        assert last.active == info[INFO_ACTIVE]
        assert last.halvings == 0 and last.fallbacks == 0
        seen.append((last.active, info[INFO_QP_ITER], info[INFO_QP_STATUS]))
    assert all(active > 0 and iters > 0 and status == QP_OK for active, iters, status in seen), seen
    assert ctrl.stats["mean_halvings"] == 0.0 and ctrl.stats["cholesky_fallbacks"] == 0
    assert ctrl.stats["active_inputs"] == sum(active for active, _, _ in seen)


def _run(name: str, mass: float | None = None, **controller):
    sc = load_builtin(name)
    if mass is not None:
        sc = sc.with_overrides(carriage_mass_kg=mass)
    return run_scenario(sc, controller=controller)


@pytest.mark.slow
def test_rti_nominal_reaches_the_peer_level() -> None:
    r = _run("nominal", method="rti")
    m = r.metrics
    assert not r.diverged
    assert m["max_position_error_moving_m"] <= 0.15e-3
    assert m["max_position_error_steady_m"] <= 0.02e-3
    assert m["controller_stats"]["qp_iteration_limit_hits"] == 0


#: Bound of the estimate of an 18 kg carriage while the first move starts: the friction switching on is taken
#: for inertia until the first deceleration tells them apart (measured peak: 23.9 kg paper, 24.6 kg rti).
START_TRANSIENT_KG = 1.4 * 18.0


def _first_stop(t: np.ndarray, z_ref: np.ndarray) -> float:
    """Time at which the reference first comes to rest after moving, s."""
    moving = np.abs(np.diff(z_ref)) > 1e-9
    k0 = int(np.argmax(moving))
    return float(t[k0 + int(np.argmax(~moving[k0:])) + 1])


@pytest.mark.slow
@pytest.mark.parametrize("method", ["paper", "rti"])
def test_mass_estimate_43_kg_from_the_start(method: str) -> None:
    """Check 43 kg from the start (18 kg in the model): <= 1 mm moving and <= 0.15 mm steady, the whole run.

    Measured: paper 0.65 / 0.053 mm, rti 0.43 / 0.009 mm (without the estimate 3.49 / 0.150 mm and
    1.42 / 0.026 mm). The estimate has the 43 kg within about 60 ms of the start and stays within 5 % of it
    from the first stop on.
    """
    r = _run("mass_change", method=method, mass_estimation=True)
    s = r.series
    t, mh = s["t_s"], s["carriage_mass_hat_kg"]
    assert r.scenario.name == "mass_change" and r.plant.mechanics.carriage_mass == 43.0
    assert r.metrics["max_position_error_moving_m"] <= 1.0e-3
    assert r.metrics["max_position_error_steady_m"] <= 0.15e-3
    assert np.all(np.abs(mh[t >= _first_stop(t, s["z_ref_m"])] - 43.0) <= 0.05 * 43.0)


@pytest.mark.slow
@pytest.mark.parametrize("method", ["paper", "rti"])
def test_payload_step_estimate_converges_within_1_5_s_of_motion(method: str) -> None:
    """18 -> 43 kg at rest: the estimate within 5 % of 43 kg 1.5 s after the motion starts, and stays there.

    Measured: 0.09 s (paper) and 0.90 s (rti; the change is found within 40 ms, the estimate then overshoots
    to 45.8 kg until the deceleration). Before the step: within 5 % of 18 kg from the first stop on, and
    within the start transient bound before it.
    """
    r = _run("payload_step", method=method, mass_estimation=True)
    s = r.series
    t, mh, zr = s["t_s"], s["carriage_mass_hat_kg"], s["z_ref_m"]
    before = t < 4.5
    assert np.all(np.abs(mh[before & (t >= _first_stop(t, zr))] - 18.0) <= 0.05 * 18.0)
    assert np.all(mh[before] <= START_TRANSIENT_KG)
    moving = np.r_[False, np.abs(np.diff(zr)) > 1e-9]
    t_move = t[np.nonzero(moving & (t > 4.5))[0][0]]
    assert np.all(np.abs(mh[t >= t_move + 1.5] - 43.0) <= 0.05 * 43.0)
    assert r.metrics["max_position_error_steady_m"] <= 0.15e-3


@pytest.mark.slow
def test_mass_estimate_does_not_drift_under_sensor_faults() -> None:
    """Pressure offset, frozen sensor, encoder glitch: the estimate of the 18 kg carriage stays within 5 %.

    From the first fault (t = 2 s) on; measured: 0.45 kg. Before it, the start of the first move is bounded
    by the start transient.
    """
    r = _run("sensor_faults", mass_estimation=True)
    s = r.series
    t, mh = s["t_s"], s["carriage_mass_hat_kg"]
    assert not r.diverged
    assert min(time for time, text in r.events if text.startswith("start")) == pytest.approx(2.0)
    assert np.all(np.abs(mh[t >= 2.0] - 18.0) <= 0.05 * 18.0)
    assert np.all(np.abs(mh - 18.0) <= START_TRANSIENT_KG - 18.0)


def test_default_config_is_the_paper_method() -> None:
    cfg = ControllerConfig()
    assert cfg.method == "paper" and not cfg.mass_estimation and not cfg.observer_phi_gain
    lit = ControllerConfig.paper_literal()
    changed = {f.name for f in dataclasses.fields(cfg) if getattr(cfg, f.name) != getattr(lit, f.name)}
    assert changed == {"velocity_filter", "velocity_prediction", "observer_phi_gain", "error_scales"}


@pytest.mark.slow
def test_paper_literal_preset_runs_nominal_without_divergence() -> None:
    """The paper's exact choices: unweighted SI end error, QR/SVD solve in every sample, no divergence."""
    lit, dflt = ControllerConfig.paper_literal(), ControllerConfig()
    over = {
        f.name: getattr(lit, f.name)
        for f in dataclasses.fields(lit)
        if getattr(lit, f.name) != getattr(dflt, f.name)
    }
    r = _run("nominal", **over)
    stats = r.metrics["controller_stats"]
    assert not r.diverged
    assert stats["cholesky_fallbacks"] == stats["steps"]  # cond(S) ~ 1e13 with W = I: QR/SVD every sample
    assert r.metrics["max_position_error_moving_m"] <= 2.0e-3  # the paper's bar (measured: 1.74 mm)
    assert r.metrics["max_position_error_steady_m"] <= 0.3e-3
