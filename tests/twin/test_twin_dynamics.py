"""Dynamics of the twin: equilibrium, gravity, payload and supply changes, hysteresis and friction."""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pam_axis.twin.params import PlantParameters
from pam_axis.twin.physics.friction import coulomb
from pam_axis.twin.plant import Twin

CLOSED = (5.0, 5.0)


def run(twin: Twin, voltages: tuple[float, float], periods: int) -> np.ndarray:
    """Carriage positions after each period."""
    out = []
    for _ in range(periods):
        twin.step(voltages)
        out.append(twin.state().z)
    return np.array(out)


def test_gravity_coefficient_is_the_stated_one() -> None:
    """The destabilising term of eq. (1): (m_R / 2 l + m_A l_A) g = 12.4 N m (docs/parameters.md)."""
    assert Twin().gravity_torque_coefficient() == pytest.approx(12.4, abs=0.05)


def test_equal_pressures_at_centre_hold_still(frictionless_params: PlantParameters) -> None:
    """At phi = 0 with equal pressures and closed valves: no net torque; the carriage stays put (1 s)."""
    twin = Twin(frictionless_params)
    with twin:
        twin.reset(0.0, 4e5, 4e5)
        z = run(twin, CLOSED, 500)
    assert np.abs(z).max() < 1e-9
    assert abs(twin.state().phi_dot) < 1e-9


def test_muscles_stabilise_the_inverted_pendulum(frictionless_params: PlantParameters) -> None:
    """1 mm off centre at equal pressures, valves closed: the carriage swings back.

    The muscles' stiffness (elastic and trapped air) beats the unstable gravity term, so the carriage stays
    bounded (2 s, no friction) instead of falling as it does with slack muscles (next test).
    """
    twin = Twin(frictionless_params)
    with twin:
        twin.reset(1e-3, 4e5, 4e5)
        z = run(twin, CLOSED, 1000)
    assert np.abs(z).max() < 1.05e-3
    assert z.min() < 0.0  # it swings back through the centre


def test_slack_muscles_fall_like_the_inverted_pendulum(frictionless_params: PlantParameters) -> None:
    """Both valves venting (muscles at 1 bar, slack): only the gravity term of eq. (1) acts.

    The rocker falls as J(phi) phi_ddot = (m_R / 2 l + m_A l_A) g sin(phi) - 2 m_C l^2 (1 + tan^2)^2 tan phi
    phi_dot^2.
    """
    params = frictionless_params
    twin = Twin(params)
    mech = params.mechanics
    lever = mech.lever_length
    g_coef = twin.gravity_torque_coefficient()

    def rhs(_t: float, y: np.ndarray) -> list[float]:
        phi, rate = y
        t = math.tan(phi)
        sec4 = (1 + t * t) ** 2
        j = (
            mech.carriage_mass * lever * lever * sec4
            + mech.rocker_inertia
            + mech.rod_mass * mech.mount_height**2
        )
        k = 2 * mech.carriage_mass * lever * lever * sec4 * t * rate**2 - g_coef * math.sin(phi)
        return [rate, -k / j]

    z0 = 0.01
    with twin:
        twin.reset(z0, 1.0e5, 1.0e5)
        z = run(twin, (0.0, 0.0), 750)
        assert twin.state().force_left == 0.0 and twin.state().force_right == 0.0
    sol = solve_ivp(rhs, (0.0, 1.5), [math.atan(z0 / lever), 0.0], rtol=1e-10, atol=1e-12, t_eval=[1.5])
    z_ref = lever * math.tan(sol.y[0, -1])
    assert z[-1] > 2.5 * z0  # it does fall
    assert z[-1] == pytest.approx(z_ref, rel=0.01)


@pytest.mark.parametrize("z", [-0.33, -0.12, 0.05, 0.25, 0.33])
def test_equilibrium_pressures_hold_at_rest(z: float) -> None:
    twin = Twin()
    p_l, p_r = twin.equilibrium_pressures(z, 4e5)
    assert p_l + p_r == pytest.approx(8e5)
    hinge = twin.model.joint("rocker_hinge").dofadr[0]
    with twin:
        twin.reset(z, p_l, p_r)
        # 1e-3 rad/s^2 is 0.01 N m on J: the residual of the soft chain carrying the head slider's weight
        assert abs(twin.data.qacc[hinge]) < 1e-3
        zs = run(twin, CLOSED, 50)  # 0.1 s; the closed valves leak slowly (1 % of C_max per port)
    assert np.abs(zs - z).max() < 5e-5


def test_equilibrium_at_workspace_end_matches_parameter_sheet() -> None:
    """Holding at -0.33 m with 4 bar mean: 2.54 / 5.46 bar (docs/parameters.md, section 10)."""
    p_l, p_r = Twin().equilibrium_pressures(-0.33, 4e5)
    assert p_l / 1e5 == pytest.approx(2.54, abs=0.01)
    assert p_r / 1e5 == pytest.approx(5.46, abs=0.01)


def test_equilibrium_infeasible_raises() -> None:
    with pytest.raises(ValueError, match="slack"):
        Twin().equilibrium_pressures(0.33, 1.3e5)
    with pytest.raises(ValueError, match="outside"):
        Twin().equilibrium_pressures(0.33, 6.5e5)
    with pytest.raises(ValueError, match="end stops"):
        Twin().equilibrium_pressures(0.5, 4e5)


def test_heavier_carriage_is_slower() -> None:
    """43 kg: the same open-loop input moves the carriage measurably less (the mass reaches the dynamics)."""
    moved = {}
    for mass in (18.0, 43.0):
        twin = Twin(PlantParameters().with_carriage_mass(mass))
        with twin:
            twin.reset(0.0, 4e5, 4e5)
            moved[mass] = run(twin, (7.0, 3.0), 150)[-1]
    assert moved[18.0] > 0.05
    assert moved[43.0] < 0.75 * moved[18.0]


def test_set_carriage_mass_mid_run_equals_a_heavy_build() -> None:
    """A payload step keeps the state and from then on is the same plant as one built with that mass."""
    twin = Twin()
    heavy = Twin(PlantParameters().with_carriage_mass(43.0))
    with twin:
        twin.reset(0.0, 4e5, 4e5)
        run(twin, (7.0, 3.0), 50)
        before = twin.state()
        twin.set_carriage_mass(43.0)
        after = twin.state()
        assert dataclasses.astuple(after) == dataclasses.astuple(before)
        assert twin.carriage_mass == pytest.approx(43.0)
        assert twin.params.mechanics.carriage_mass == 43.0
        # the heavy build in the same state
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        state = np.empty(mujoco.mj_stateSize(twin.model, spec))
        mujoco.mj_getState(twin.model, twin.data, state, spec)
        mujoco.mj_setState(heavy.model, heavy.data, state, spec)
        mujoco.mj_forward(heavy.model, heavy.data)
        z_twin = run(twin, (7.0, 3.0), 100)
        z_heavy = run(heavy, (7.0, 3.0), 100)
    np.testing.assert_allclose(z_twin, z_heavy, rtol=0, atol=1e-9)


def test_supply_pressure_change_reaches_the_valves() -> None:
    """A supply drop mid-run: the muscle fills more slowly and settles at the new supply."""
    rates = {}
    for supply in (7e5, 5e5):
        twin = Twin()
        with twin:
            twin.reset(0.0, 3e5, 3e5)
            twin.set_supply_pressure(supply)
            twin.step((10.0, 5.0))
            p0 = twin.state().p_left
            twin.step((10.0, 5.0))
            rates[supply] = twin.state().p_left - p0
            run(twin, (10.0, 5.0), 600)
            assert twin.state().p_left == pytest.approx(supply, rel=0.01)
    assert rates[5e5] < 0.8 * rates[7e5]
    with pytest.raises(ValueError, match=r"Supply\.supply_pressure = 90000\.0 Pa is out of range"):
        Twin().set_supply_pressure(0.9e5)
    twin = Twin()
    twin.set_supply_pressure(6e5)
    assert twin.params.supply.supply_pressure == 6e5 == twin.supply_pressure


def test_hysteresis_is_dissipative() -> None:
    """F = F_static (1 - h tanh(d(dl)/dt / v_h)): lower while contracting, higher while stretched, +-3 %."""
    twin = Twin()
    phys = twin.physics
    dl, p, fmax = 0.08, 4e5, 1e4
    static = phys.tension(dl, 0.0, p, fmax)
    contracting = phys.tension(dl, 0.2, p, fmax)
    stretched = phys.tension(dl, -0.2, p, fmax)
    assert contracting == pytest.approx(0.97 * static, rel=1e-6)
    assert stretched == pytest.approx(1.03 * static, rel=1e-6)
    # the actuator force MuJoCo applies is the same (moving state, hysteresis on)
    with twin:
        twin.reset(0.0, 5e5, 3e5)
        run(twin, (6.0, 4.0), 20)
        f_l, f_r = twin.muscle_forces()
        twin.data.qfrc_applied[:] = 0.0
        mujoco.mj_forward(twin.model, twin.data)
        assert -twin.data.actuator("muscle_left").force[0] == pytest.approx(f_l, rel=1e-12)
        assert -twin.data.actuator("muscle_right").force[0] == pytest.approx(f_r, rel=1e-12)
        assert twin.state().z_dot > 0.01  # left contracting: below its static force
        dl_l = twin.state().contraction_left
        assert f_l < phys.tension(dl_l, 0.0, twin.state().p_left, 1e4)


def test_friction_damps_the_oscillation(frictionless_params: PlantParameters) -> None:
    """Friction damps the free oscillation about the centre (valves closed).

    Without friction it keeps its 2 mm swing; with the guideway and pivot friction it dies out.
    """
    swing = {}
    for name, params in (("off", frictionless_params), ("on", PlantParameters())):
        twin = Twin(params)
        with twin:
            twin.reset(2e-3, 4e5, 4e5)
            z = run(twin, CLOSED, 1000)
        swing[name] = np.ptp(z[-500:])
    assert swing["off"] > 1.8e-3
    assert swing["on"] < 0.2 * swing["off"]


def test_coulomb_friction_opposes_motion() -> None:
    assert coulomb(0.1, 10.0, 0.005) == pytest.approx(-10.0)
    assert coulomb(-0.1, 10.0, 0.005) == pytest.approx(10.0)
    assert coulomb(0.0, 10.0, 0.005) == 0.0  # exact: tanh(0) = 0
    assert coulomb(0.1, 0.0, 0.005) == 0.0  # exact: no friction level, no force
    twin = Twin()
    with twin:
        twin.reset(0.0, 4e5, 4e5)
        run(twin, (7.0, 3.0), 30)
        # the passive callback adds the Coulomb parts to MuJoCo's passive force (the viscous part is damping)
        d, m = twin.data, twin.model
        cart = m.joint("carriage_slide").dofadr[0]
        hinge = m.joint("rocker_hinge").dofadr[0]
        viscous = -m.dof_damping[cart] * d.qvel[cart]
        assert d.qfrc_passive[cart] - viscous == pytest.approx(-10.0, rel=1e-3)
        assert d.qfrc_passive[hinge] == pytest.approx(-0.1, rel=1e-3)
