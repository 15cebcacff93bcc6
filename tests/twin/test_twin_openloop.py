"""Open loop: the twin against an independent integration of the paper's reduced model.

The reduced model is eq. (1) (J(phi), k(phi, phi_dot)), the torque of eq. (2) with the cross products written
out, eq. (6) for the pressures, the ISO 6358 valve and the second-order spool, integrated by scipy's
``solve_ivp`` (RK45, tight tolerances) segment by segment over the held voltages. Friction and hysteresis off.
The same valve-voltage sequence (steps and ramps, 1 s) must give phi within 1e-3 rad and pressures within
0.02 bar. The reference's pneumatics (eq. 3-7, ISO 6358 valve) come from ``tests/helpers/paper_model.py``,
written
from the paper's printed form: it calls none of the product's formula functions, so a wrong formula there
cannot agree with itself here.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import paper_model as pm
import pytest
from scipy.integrate import solve_ivp

from pam_axis.twin.params import PlantParameters
from pam_axis.twin.plant import Twin

PERIOD = 2.0e-3


class ReducedModel:
    """The paper's reduced model with valve and spool; state (phi, phi_dot, p_l, p_r, x_l, v_l, x_r, v_r)."""

    def __init__(self, params: PlantParameters, paper: SimpleNamespace) -> None:
        self.p = params
        self.paper = paper
        self.omega = 2.0 * math.pi * params.valve.spool_frequency

    def rhs(self, _t: float, y: np.ndarray, u_l: float, u_r: float) -> list[float]:
        prm = self.p
        phi, phi_dot, p_l, p_r, x_l, v_l, x_r, v_r = (float(v) for v in y)
        rt0 = prm.supply.gas_constant * prm.supply.temperature
        forces, pdots = [], []
        for left, p, x in ((True, p_l, x_l), (False, p_r, x_r)):
            f = pm.force(prm, pm.contraction(prm, phi, left), p)
            forces.append(min(max(f, 0.0), prm.muscle.max_force))
            u = rt0 * pm.valve_mass_flow(prm, x, p)  # the spool position acts as the valve voltage
            pdots.append(pm.pressure_rate(prm, phi, phi_dot, p, u, left))
        tau = self.paper.drive_torque(prm, phi, forces[0], forces[1])
        phi_ddot = (tau - self.paper.k_term(prm, phi, phi_dot)) / self.paper.inertia(prm, phi)
        w, z = self.omega, prm.valve.spool_damping
        return [
            phi_dot,
            phi_ddot,
            pdots[0],
            pdots[1],
            v_l,
            w * w * (u_l - x_l) - 2 * z * w * v_l,
            v_r,
            w * w * (u_r - x_r) - 2 * z * w * v_r,
        ]

    def simulate(self, y0: list[float], voltages: np.ndarray) -> np.ndarray:
        """States at the end of each 2 ms period, voltages held per period (rows of ``voltages``)."""
        y = np.asarray(y0, dtype=float)
        out = []
        atol = np.array([1e-9, 1e-8, 1e-2, 1e-2, 1e-8, 1e-6, 1e-8, 1e-6])
        for u_l, u_r in voltages:
            sol = solve_ivp(self.rhs, (0.0, PERIOD), y, method="RK45", rtol=1e-9, atol=atol, args=(u_l, u_r))
            y = sol.y[:, -1]
            out.append(y.copy())
        return np.array(out)


def valve_sequence(duration: float = 1.0) -> np.ndarray:
    """Give steps and ramps of both valves (V), one row per 2 ms period, the carriage inside the stops."""
    t = np.arange(round(duration / PERIOD)) * PERIOD
    u_l = np.full_like(t, 5.0)
    u_r = np.full_like(t, 5.0)
    # 0.05 s: step, left fills and right vents (carriage to +x)
    sel = (t >= 0.05) & (t < 0.25)
    u_l[sel], u_r[sel] = 6.2, 3.8
    # 0.25..0.45 s: ramp the other way
    sel = (t >= 0.25) & (t < 0.45)
    frac = (t[sel] - 0.25) / 0.2
    u_l[sel] = 6.2 - 2.6 * frac
    u_r[sel] = 3.8 + 2.6 * frac
    # 0.45..0.7 s: hold the crossed command, then closed
    sel = (t >= 0.45) & (t < 0.6)
    u_l[sel], u_r[sel] = 3.6, 6.4
    sel = (t >= 0.7) & (t < 0.85)
    u_l[sel], u_r[sel] = 5.8, 5.0
    sel = t >= 0.85
    u_l[sel] = 5.0 + 2.0 * np.sin(2 * np.pi * 6.0 * (t[sel] - 0.85))
    u_r[sel] = 5.0 - 1.0 * np.sin(2 * np.pi * 6.0 * (t[sel] - 0.85))
    return np.column_stack([u_l, u_r])


def run_twin(params: PlantParameters, voltages: np.ndarray, p0: float = 4.0e5) -> np.ndarray:
    """(phi, p_l, p_r, z, chain error) at the end of each period."""
    twin = Twin(params)
    with twin:
        twin.reset(0.0, p0, p0)
        rows = []
        for u in voltages:
            twin.step(u)
            s = twin.state()
            rows.append((s.phi, s.p_left, s.p_right, s.z, twin.chain_error()))
    return np.array(rows)


@pytest.fixture
def open_loop(paper: SimpleNamespace, frictionless_params: PlantParameters) -> dict[str, np.ndarray]:
    params = frictionless_params
    volts = valve_sequence()
    twin_rows = run_twin(params, volts)
    ref = ReducedModel(params, paper).simulate([0.0, 0.0, 4.0e5, 4.0e5, 5.0, 0.0, 5.0, 0.0], volts)
    return {"twin": twin_rows, "ref": ref, "volts": volts}


def test_open_loop_matches_reduced_model(open_loop: dict[str, np.ndarray]) -> None:
    """The same 1 s valve sequence: phi within 1e-3 rad, pressures within 0.02 bar of the reduced model."""
    twin_rows, ref = open_loop["twin"], open_loop["ref"]
    # the sequence really moves the axis over a large part of the workspace
    z = twin_rows[:, 3]
    assert z.max() > 0.1 and z.min() < -0.05
    assert np.abs(z).max() < 0.33
    phi_err = np.abs(twin_rows[:, 0] - ref[:, 0]).max()
    p_err = max(np.abs(twin_rows[:, 1] - ref[:, 2]).max(), np.abs(twin_rows[:, 2] - ref[:, 3]).max())
    # the twin's explicit 0.5 ms steps against RK45: first order in dt (mjcf/README.md); measured 8.6e-4 rad
    assert phi_err < 1e-3, f"max phi error {phi_err:.3g} rad"
    # measured 0.0066 bar
    assert p_err < 0.02e5, f"max pressure error {p_err / 1e5:.3g} bar"
    # and the chain stayed closed all along: carriage position = l tan(phi); measured 1.5 um
    lever = PlantParameters().mechanics.lever_length
    assert np.abs(z - lever * np.tan(twin_rows[:, 0])).max() < 4e-6
    assert twin_rows[:, 4].max() < 4e-6
