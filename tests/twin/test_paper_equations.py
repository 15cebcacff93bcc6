"""Eq. (3)-(7) and the ISO 6358 valve of the product against the paper's printed form, at interior points.

The reference formulas are in ``tests/helpers/paper_model.py``, written from the paper (force in kappa and
gauge bar,
volume and pressure rate as printed, the ISO 6358 flow with the valve opening) without calling the product's
formula functions. They are compared with the shared physics (:mod:`pam_axis.twin.physics`) and with the
controller's own model (:mod:`pam_axis.control.model`), which composes it into the state equation.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import paper_model as pm
import pytest

from pam_axis.control.model import NominalModel
from pam_axis.twin.params import Muscle, PlantParameters
from pam_axis.twin.physics import kinematics
from pam_axis.twin.physics.muscle import force_coefficients, muscle_force, pressure_rate, volume
from pam_axis.twin.physics.valve import conductances, iso6358_flow, muscle_mass_flow

PARAMS = PlantParameters()
#: Interior rocker angles (rad), about z = -0.30 .. +0.31 m, and absolute pressures (Pa) inside 1..7 bar.
PHIS = (-0.38, -0.17, 0.04, 0.22, 0.39)
PRESSURES = (1.7e5, 3.2e5, 4.6e5, 6.3e5)
#: Contractions kappa inside 0..25 %, not at the polynomial's knots.
KAPPAS = (0.023, 0.071, 0.118, 0.163, 0.214)
#: Valve voltages: venting, inside the overlap, filling; partly and fully open.
VOLTAGES = (0.4, 2.3, 4.2, 4.95, 5.05, 5.7, 7.6, 9.8)


def _contraction(phi: float, side: float) -> tuple[float, float, float]:
    mech = PARAMS.mechanics
    return kinematics.contraction(
        phi,
        PARAMS.muscle.length,
        mech.mount_height,
        PARAMS.frame_mount_offset,
        mech.rocker_mount_offset,
        side,
    )


@pytest.mark.parametrize("force_map", ["datasheet", "measured"])
def test_eq7_force_against_the_kappa_gauge_bar_polynomial(force_map: str) -> None:
    """F = sum alpha_m kappa^m p_g - sum beta_n kappa^n, through the SI and absolute-pressure conversion."""
    params = PlantParameters(muscle=Muscle.with_force_map(force_map))
    fa, fb = force_coefficients(params.muscle)
    for kappa, p in itertools.product(KAPPAS, PRESSURES):
        dl = kappa * params.muscle.length
        expected = pm.force(params, dl, p)
        f, df_ddl, df_dp = muscle_force(fa, fb, dl, p)
        # the polynomial is evaluated to rounding: 1e-9 N on forces of -600..1400 N (measured 2e-13 N)
        assert f == pytest.approx(expected, abs=1e-9), (kappa, p)
        h_dl, h_p = 1e-7, 1.0
        fd_dl = (pm.force(params, dl + h_dl, p) - pm.force(params, dl - h_dl, p)) / (2 * h_dl)
        fd_p = (pm.force(params, dl, p + h_p) - pm.force(params, dl, p - h_p)) / (2 * h_p)
        assert df_ddl == pytest.approx(fd_dl, rel=1e-6, abs=1e-3)
        assert df_dp == pytest.approx(fd_p, rel=1e-7)


def test_eq7_datasheet_values_at_known_points() -> None:
    """Fit A at 6 bar gauge and kappa = 0 gives 6 alpha_0 - beta_0 = 1516 N (FESTO: 1500 N max force)."""
    fa, fb = force_coefficients(PARAMS.muscle)
    assert muscle_force(fa, fb, 0.0, 7.0e5)[0] == pytest.approx(6 * 253.505 - 4.857, abs=1e-9)
    assert muscle_force(fa, fb, 0.0, 1.0e5)[0] == pytest.approx(-4.857, abs=1e-9)  # gauge zero


def test_eq5_volume_and_its_partials() -> None:
    mus = PARAMS.muscle
    for kappa, p in itertools.product(KAPPAS, PRESSURES):
        dl = kappa * mus.length
        v, v_p, v_dl, v_dldl, v_dlp = volume(mus.volume_a, mus.volume_b0, mus.volume_b1, dl, p)
        dv_dp, dv_ddl = pm.volume_partials(PARAMS, dl, p)
        assert v == pytest.approx(pm.volume(PARAMS, dl, p), rel=1e-12)
        assert v_p == pytest.approx(dv_dp, rel=1e-12)
        assert v_dl == pytest.approx(dv_ddl, rel=1e-12)
        # the second partials: central differences of the paper's dV/d(dl) (a polynomial in dl, linear in p)
        h_dl, h_p = 1e-5, 1e3
        d2_dldl = (
            pm.volume_partials(PARAMS, dl + h_dl, p)[1] - pm.volume_partials(PARAMS, dl - h_dl, p)[1]
        ) / (2 * h_dl)
        d2_dlp = (pm.volume_partials(PARAMS, dl, p + h_p)[1] - pm.volume_partials(PARAMS, dl, p - h_p)[1]) / (
            2 * h_p
        )
        assert v_dldl == pytest.approx(d2_dldl, rel=1e-6)
        assert v_dlp == pytest.approx(d2_dlp, rel=1e-6)
    # docs/parameters.md: V = 271, 448, 596 cm^3 at kappa = 0, 10, 25 % (at 1 bar abs, where b_0 + b_1 p = 1)
    for kappa, cm3 in ((0.0, 271.0), (0.10, 448.0), (0.25, 596.0)):
        v = volume(mus.volume_a, mus.volume_b0, mus.volume_b1, kappa * mus.length, 1.0e5)[0]
        assert v * 1e6 == pytest.approx(cm3, abs=1.0)


def test_eq3_eq4_contraction_and_its_phi_derivative() -> None:
    for phi, side in itertools.product(PHIS, (kinematics.LEFT, kinematics.RIGHT)):
        left = side == kinematics.LEFT
        dl, dl1, _ = _contraction(phi, side)
        assert dl == pytest.approx(pm.contraction(PARAMS, phi, left), abs=1e-12)
        # central difference of eq. (4): truncation ~1e-13 m/rad (measured agreement 3e-11 m/rad)
        assert dl1 == pytest.approx(pm.contraction_rate(PARAMS, phi, left), abs=1e-9)


def test_eq6_pressure_rate() -> None:
    mus = PARAMS.muscle
    for phi, phi_dot, p, u in itertools.product(PHIS, (-1.1, 0.4), PRESSURES, (-2.5, 0.0, 1.8)):
        for side in (kinematics.LEFT, kinematics.RIGHT):
            dl, dl1, _ = _contraction(phi, side)
            got = pressure_rate(
                mus.volume_a, mus.volume_b0, mus.volume_b1, mus.polytropic_exponent, dl, dl1 * phi_dot, p, u
            )
            expected = pm.pressure_rate(PARAMS, phi, phi_dot, p, u, side == kinematics.LEFT)
            # rates up to ~30 bar/s; the reference's d(dl)/dphi is a central difference (rel ~1e-10)
            assert got == pytest.approx(expected, rel=1e-7, abs=1e-2), (phi, phi_dot, p, u)


def test_iso6358_flow_with_the_valve_opening() -> None:
    val, sup = PARAMS.valve, PARAMS.supply
    for voltage, p in itertools.product(VOLTAGES, PRESSURES):
        c_fill, c_vent = conductances(
            voltage, val.sonic_conductance, val.closed_voltage, val.max_voltage, val.overlap, val.leakage
        )
        assert (c_fill, c_vent) == pytest.approx(pm.port_conductances(PARAMS, voltage), rel=1e-12)
        mdot = muscle_mass_flow(
            c_fill,
            c_vent,
            val.critical_ratio,
            val.reference_density,
            val.reference_temperature,
            p,
            sup.supply_pressure,
            sup.exhaust_pressure,
            sup.temperature,
        )
        assert mdot == pytest.approx(pm.valve_mass_flow(PARAMS, voltage, p), rel=1e-12, abs=1e-15)
    # each regime of Psi: choked (r <= b), subsonic, and the direction of the flow
    c = val.sonic_conductance
    for p_up, p_down in ((7.0e5, 1.5e5), (7.0e5, 4.0e5), (4.0e5, 3.9e5), (2.0e5, 6.0e5)):
        got = iso6358_flow(
            c,
            val.critical_ratio,
            val.reference_density,
            val.reference_temperature,
            p_up,
            p_down,
            sup.temperature,
        )
        up, down, sign = (p_up, p_down, 1.0) if p_up >= p_down else (p_down, p_up, -1.0)
        assert got == pytest.approx(sign * pm.iso6358(PARAMS, c, up, down), rel=1e-12)
    # docs/parameters.md: choked fill at 7 bar, 22.8 g/s
    assert pm.iso6358(PARAMS, c, 7.0e5, 1.0e5) * 1e3 == pytest.approx(22.8, abs=0.05)


def test_control_model_state_equation(paper) -> None:
    """The controller's f(x, u): eq. (1) with the eq. (2) torque of the eq. (7) forces, and eq. (6)."""
    model = NominalModel.nominal()
    params = model.params
    for phi, phi_dot, (p_l, p_r), tau_u in itertools.product(
        PHIS, (-0.9, 0.0, 0.6), ((4.6e5, 3.2e5), (3.9e5, 5.1e5)), (0.0, 7.5)
    ):
        u = (1.3, -0.8)
        f = model.rhs(np.array([phi, phi_dot, p_l, p_r]), np.array(u), tau_u)
        forces = [
            pm.force(params, pm.contraction(params, phi, left), p) for left, p in ((True, p_l), (False, p_r))
        ]
        assert min(forces) > 0.0  # interior: both muscles taut
        tau = paper.drive_torque(params, phi, forces[0], forces[1])
        phi_ddot = (tau - tau_u - paper.k_term(params, phi, phi_dot)) / paper.inertia(params, phi)
        assert f[0] == phi_dot
        assert f[1] == pytest.approx(phi_ddot, rel=1e-9, abs=1e-9)
        for i, (left, p, ui) in enumerate(((True, p_l, u[0]), (False, p_r, u[1]))):
            assert f[2 + i] == pytest.approx(
                pm.pressure_rate(params, phi, phi_dot, p, ui, left), rel=1e-7, abs=1e-2
            )


def test_control_model_input_bounds_are_the_nominal_valve_fully_open() -> None:
    """u_max / u_min: R_L T_0 times the ISO 6358 flow one port fully open, the other leaking, C 10 % low."""
    model = NominalModel.nominal()
    params = model.params
    c = params.valve.sonic_conductance * model.conductance_factor
    leak = c * params.valve.leakage
    rt0 = params.supply.gas_constant * params.supply.temperature
    sup, exh = params.supply.supply_pressure, params.supply.exhaust_pressure
    for p in PRESSURES:
        u_min, u_max = model.input_bounds(p)
        fill_max = pm.iso6358(params, c, sup, p) - pm.iso6358(params, leak, p, exh)
        vent_max = pm.iso6358(params, leak, sup, p) - pm.iso6358(params, c, p, exh)
        assert u_max == pytest.approx(rt0 * fill_max, rel=1e-12)
        assert u_min == pytest.approx(rt0 * vent_max, rel=1e-12)
        assert math.copysign(1.0, u_min) == -1.0 and u_max > 0.0
