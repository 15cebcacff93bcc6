"""The controller's model: eq. (1)-(7) composed from the shared physics, its Euler map and exact Jacobians."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pam_axis.control.model import (
    CMAX,
    LAYOUT,
    LEAK,
    N_INPUT,
    N_STATE,
    NO_FRICTION,
    OFFSET,
    PEXH,
    PSUP,
    RT0,
    THETA_SIZE,
    NominalModel,
    drive_torque,
    input_bounds,
    mechanics_terms,
)
from pam_axis.twin.params import Friction, PlantParameters
from pam_axis.twin.physics.friction import coulomb
from pam_axis.twin.physics.muscle import force_coefficients, muscle_force
from pam_axis.twin.physics.valve import muscle_mass_flow

TS = 0.002


#: A friction the model knows (an identified rig): every term on, smoothing different from the defaults.
KNOWN_FRICTION = Friction(
    carriage_coulomb=19.5,
    carriage_viscous=39.7,
    carriage_smoothing=0.004,
    pivot_coulomb=0.3,
    pivot_smoothing=0.006,
)


@pytest.fixture(scope="module")
def model() -> NominalModel:
    return NominalModel.nominal()


@pytest.fixture(scope="module", params=["paper", "known friction"])
def any_model(request) -> NominalModel:
    """Give the paper's model and one that knows a friction (the Jacobians must hold for both)."""
    if request.param == "paper":
        return NominalModel.nominal()
    return NominalModel.from_parameters(PlantParameters(), friction=KNOWN_FRICTION)


def _states(rng: np.random.Generator, n: int, slow: bool = False):
    """Random states, inputs and disturbances; ``slow``: rates inside the friction's tanh smoothing."""
    x = np.column_stack(
        [
            rng.uniform(-0.45, 0.45, n),
            rng.uniform(-0.01, 0.01, n) if slow else rng.uniform(-2.5, 2.5, n),
            rng.uniform(1.5e5, 6.8e5, n),
            rng.uniform(1.5e5, 6.8e5, n),
        ]
    )
    u = rng.uniform(-1.8e3, 1.8e3, (n, 2))
    return x, u, rng.uniform(-30.0, 30.0, n)


def test_layout_packs_every_parameter_once(model):
    sizes = sum(size for _, size in LAYOUT)
    assert sizes == THETA_SIZE == model.theta.size
    assert len(set(LAYOUT.names)) == len(LAYOUT.entries)
    assert not model.theta.flags.writeable
    p = PlantParameters()
    assert model.theta[OFFSET["carriage_mass"]] == p.mechanics.carriage_mass == 18.0
    assert model.theta[OFFSET["frame_mount_offset"]] == pytest.approx(p.frame_mount_offset)
    fa, fb = force_coefficients(p.muscle)
    np.testing.assert_array_equal(model.theta[OFFSET["force_a"] : OFFSET["force_a"] + 4], fa)
    np.testing.assert_array_equal(model.theta[OFFSET["force_b"] : OFFSET["force_b"] + 5], fb)


def test_nominal_valve_is_assumed_ten_percent_low(model):
    true = PlantParameters().valve.sonic_conductance
    assert model.theta[OFFSET["sonic_conductance"]] == pytest.approx(0.9 * true)
    assert model.valve.sonic_conductance == pytest.approx(0.9 * true)
    with pytest.raises(ValueError, match="conductance_factor"):
        NominalModel.from_parameters(PlantParameters(), 0.0)


def test_mechanics_terms_are_eq1(model):
    m = PlantParameters().mechanics
    for phi, w in [(0.0, 0.0), (0.3, 1.2), (-0.41, -2.0)]:
        sec2 = 1.0 + math.tan(phi) ** 2
        j = m.carriage_mass * m.lever_length**2 * sec2**2 + m.rocker_inertia + m.rod_mass * m.mount_height**2
        k = 2.0 * m.carriage_mass * m.lever_length**2 * sec2**2 * math.tan(phi) * w * w - (
            0.5 * m.rocker_mass * m.lever_length + m.rod_mass * m.mount_height
        ) * m.gravity * math.sin(phi)
        jj, _, kk, _, _ = mechanics_terms(model.theta, phi, w)
        assert jj == pytest.approx(j, rel=1e-12)
        assert kk == pytest.approx(k, rel=1e-12, abs=1e-12)
    # docs/parameters.md: J(0) = 10.9 kg m^2, J(phi at 0.33 m) = 15.2 kg m^2
    assert mechanics_terms(model.theta, 0.0, 0.0)[0] == pytest.approx(10.9, abs=0.05)
    assert mechanics_terms(model.theta, math.atan(0.33 / 0.75), 0.0)[0] == pytest.approx(15.2, abs=0.1)


def test_drive_torque_is_eq2_cross_product(model):
    """Torque tau = e_x . sum_i F_i r_Fi x e_Mi with the mounts of eq. (3), against the virtual-work form."""
    p = PlantParameters()
    m, mu = p.mechanics, p.muscle
    la, b, a, lm = m.mount_height, m.rocker_mount_offset, p.frame_mount_offset, mu.length
    fa, fb = force_coefficients(mu)
    for phi, pl, pr in [(0.0, 5e5, 3e5), (0.35, 4e5, 4.5e5), (-0.2, 2.5e5, 6e5)]:
        tau = 0.0
        for side, pres in ((1.0, pl), (-1.0, pr)):
            # (y, z) of the rocker mount and the frame mount; d = frame - rocker as in eq. (3)
            r = np.array(
                [la * math.cos(phi) - side * b * math.sin(phi), la * math.sin(phi) + side * b * math.cos(phi)]
            )
            frame = np.array([la, side * a])
            d = frame - r
            force, _, _ = muscle_force(fa, fb, lm - np.linalg.norm(d), pres)
            e = d / np.linalg.norm(d)
            tau += force * (r[0] * e[1] - r[1] * e[0])  # x-component of r x F in the (x, y, z) frame
        assert drive_torque(model.theta, phi, pl, pr)[0] == pytest.approx(tau, rel=1e-10)
    # a higher left pressure turns the rocker towards +phi (left muscle pulls towards +z)
    assert drive_torque(model.theta, 0.0, 5e5, 3e5)[0] > 0.0


def test_paper_model_knows_no_friction(model):
    assert model.friction == NO_FRICTION
    for name in ("carriage_coulomb", "carriage_viscous", "pivot_coulomb"):
        assert model.theta[OFFSET[name]] == 0.0


def test_known_friction_is_the_plants_friction_through_the_lever():
    """The model's k gains -(F(z_dot) dz/dphi + T(phi_dot)): the plant's friction formulas, z = l tan(phi)."""
    paper = NominalModel.nominal()
    known = NominalModel.from_parameters(PlantParameters(), friction=KNOWN_FRICTION)
    lever, f = PlantParameters().mechanics.lever_length, KNOWN_FRICTION
    for phi, w in [(0.0, 0.0), (0.3, 1.2), (-0.41, -2.0), (0.1, 0.003), (-0.2, -0.002)]:
        dz_dphi = lever / math.cos(phi) ** 2
        z_dot = dz_dphi * w
        carriage = coulomb(z_dot, f.carriage_coulomb, f.carriage_smoothing) - f.carriage_viscous * z_dot
        pivot = coulomb(w, f.pivot_coulomb, f.pivot_smoothing)
        k_known = mechanics_terms(known.theta, phi, w)[2]
        k_paper = mechanics_terms(paper.theta, phi, w)[2]
        assert k_known - k_paper == pytest.approx(-(carriage * dz_dphi + pivot), rel=1e-10, abs=1e-12)
        assert mechanics_terms(known.theta, phi, w)[0] == mechanics_terms(paper.theta, phi, w)[0]


def test_model_friction_derivatives_match_finite_differences():
    known = NominalModel.from_parameters(PlantParameters(), friction=KNOWN_FRICTION)
    for phi, w in [(0.3, 1.2), (-0.41, -2.0), (0.1, 0.003), (-0.2, -0.002), (0.25, 0.0)]:
        _, _, _, dk_dphi, dk_dw = mechanics_terms(known.theta, phi, w)
        hp, hw = 1e-7, 1e-8
        fd_phi = (
            mechanics_terms(known.theta, phi + hp, w)[2] - mechanics_terms(known.theta, phi - hp, w)[2]
        ) / (2 * hp)
        fd_w = (
            mechanics_terms(known.theta, phi, w + hw)[2] - mechanics_terms(known.theta, phi, w - hw)[2]
        ) / (2 * hw)
        assert dk_dphi == pytest.approx(fd_phi, rel=1e-5, abs=1e-6)
        assert dk_dw == pytest.approx(fd_w, rel=1e-5, abs=1e-6)


def test_rhs_is_eq1_and_eq6(any_model):
    model = any_model
    rng = np.random.default_rng(1)
    x, u, tau_u = _states(rng, 20)
    for xi, ui, ti in zip(x, u, tau_u, strict=True):
        f = model.rhs(xi, ui, ti)
        jj, _, k, _, _ = mechanics_terms(model.theta, xi[0], xi[1])
        tau = drive_torque(model.theta, xi[0], xi[2], xi[3])[0]
        assert f[0] == xi[1]
        assert jj * f[1] + k == pytest.approx(tau - ti, rel=1e-10, abs=1e-9)
        np.testing.assert_allclose(model.step(xi, ui, ti, TS), xi + TS * f, rtol=1e-14)


@pytest.mark.parametrize("slow", [False, True], ids=["fast", "slow"])
def test_exact_jacobians_match_finite_differences(any_model, slow):
    model = any_model
    rng = np.random.default_rng(2)
    x, u, tau_u = _states(rng, 40, slow)
    hx = np.array([1e-6, 1e-7 if slow else 1e-5, 1.0, 1.0])
    for xi, ui, ti in zip(x, u, tau_u, strict=True):
        a, b = model.jacobians(xi, ui, ti, TS)
        assert a.shape == (N_STATE, N_STATE) and b.shape == (N_STATE, N_INPUT)
        a_fd = np.empty((4, 4))
        for j in range(4):
            dx = np.zeros(4)
            dx[j] = hx[j]
            a_fd[:, j] = (model.step(xi + dx, ui, ti, TS) - model.step(xi - dx, ui, ti, TS)) / (2 * hx[j])
        b_fd = np.empty((4, 2))
        for j in range(2):
            du = np.zeros(2)
            du[j] = 1.0
            b_fd[:, j] = (model.step(xi, ui + du, ti, TS) - model.step(xi, ui - du, ti, TS)) / 2.0
        np.testing.assert_allclose(a, a_fd, rtol=1e-6, atol=1e-9 * np.abs(a_fd).max())
        np.testing.assert_allclose(b, b_fd, rtol=1e-6, atol=1e-12)


def test_input_bounds_are_the_nominal_valve_capacity(model):
    lo, hi = model.input_bounds(4e5)
    assert lo < 0.0 < hi
    v = PlantParameters().valve
    s = PlantParameters().supply
    # choked filling from 7 bar: u = R T0 * 0.9 C rho0 p_s (leaking vent port aside)
    choked = (
        s.gas_constant * s.temperature * 0.9 * v.sonic_conductance * v.reference_density * s.supply_pressure
    )
    assert model.input_bounds(1.5e5)[1] == pytest.approx(choked, rel=0.02)
    # at the supply pressure nothing more can flow in; at the exhaust nothing more can flow out
    assert model.input_bounds(s.supply_pressure)[1] <= 0.0
    assert model.input_bounds(s.exhaust_pressure)[0] >= 0.0


def test_input_bounds_are_the_valve_flow_of_each_port_alone(model):
    """u_min, u_max from one ISO 6358 evaluation per port: the same bits as the full valve flow per port."""
    th = model.theta
    v = model.valve
    sup = PlantParameters().supply

    def flow(c_fill: float, c_vent: float, p: float) -> float:
        mdot = muscle_mass_flow(
            c_fill, c_vent, v.critical_ratio, v.reference_density, v.reference_temperature, p,
            th[PSUP], th[PEXH], sup.temperature,
        )  # fmt: skip
        return th[RT0] * mdot

    cmax, leak = th[CMAX], th[CMAX] * th[LEAK]
    for p in [0.0, 0.5e5, sup.exhaust_pressure, 1.7e5, 4e5, 6.9e5, sup.supply_pressure, 7.5e5, 1e6]:
        fill, vent = flow(1.0, 0.0, p), -flow(0.0, 1.0, p)
        assert input_bounds(th, p) == (leak * fill - cmax * vent, cmax * fill - leak * vent)
