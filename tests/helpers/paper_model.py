"""The paper's pneumatic equations written out again from their printed form, for the tests.

Nothing here imports the product's formula functions (:mod:`pam_axis.twin.physics`, :mod:`pam_axis.control`):
a wrong sign or power there must show up as a disagreement with these, not agree with itself. Only the
parameter values are shared (:class:`pam_axis.twin.params.PlantParameters`).

- eq. (3)-(4): d_Mi = sqrt(d_Miy^2 + d_Miz^2), d_Miy = -l_A cos(phi) +- b sin(phi) + l_A,
  d_Miz = -l_A sin(phi) -+ b cos(phi) +- a; dl_Mi = l_M - d_Mi (upper sign: left muscle);
- eq. (5): V = (sum_j a_j dl^j) (b_0 + b_1 p), p absolute;
- eq. (6): dp/dt = n / (V + n dV/dp p) (u - dV/ddl d(dl)/dphi p phi_dot), u = R_L T_0 mdot;
- eq. (7) in the datasheet form: F = (sum_m alpha_m kappa^m) p_g - sum_n beta_n kappa^n, kappa = dl / l_M,
  p_g gauge pressure in bar;
- ISO 6358: mdot = C rho_0 p_up sqrt(T_0 / T_up) Psi(r), r = p_down / p_up, Psi = 1 for r <= b, else
  sqrt(1 - ((r - b) / (1 - b))^2); opening C(u) = C_max sat((|u - 5 V| - 0.1 V) / 4.9 V), each port leaking
  at least 1 % of C_max.
"""

from __future__ import annotations

import math

from pam_axis.twin.params import PlantParameters

#: 1 bar in Pa, and the atmosphere the gauge pressure of eq. (7) is measured from.
BAR_PA = 1.0e5
P_ATM_PA = 1.0e5


def muscle_length(params: PlantParameters, phi: float, left: bool) -> float:
    """d_Mi(phi) of eq. (3), m."""
    m = params.mechanics
    la, b, a = m.mount_height, m.rocker_mount_offset, params.frame_mount_offset
    sg = 1.0 if left else -1.0
    d_y = -la * math.cos(phi) + sg * b * math.sin(phi) + la
    d_z = -la * math.sin(phi) - sg * b * math.cos(phi) + sg * a
    return math.hypot(d_y, d_z)


def contraction(params: PlantParameters, phi: float, left: bool) -> float:
    """dl_Mi(phi) = l_M - d_Mi(phi), eq. (4), m."""
    return params.muscle.length - muscle_length(params, phi, left)


def contraction_rate(params: PlantParameters, phi: float, left: bool, h: float = 1e-6) -> float:
    """d(dl_Mi)/dphi, m/rad, by a central difference of eq. (4), not a written-out derivative."""
    return (contraction(params, phi + h, left) - contraction(params, phi - h, left)) / (2.0 * h)


def force(params: PlantParameters, dl: float, p_abs: float) -> float:
    """Eq. (7) as identified: F = (sum alpha_m kappa^m) p_g[bar] - sum beta_n kappa^n, N (no clipping)."""
    mus = params.muscle
    kappa = dl / mus.length
    p_g_bar = (p_abs - P_ATM_PA) / BAR_PA
    fbar = sum(alpha * kappa**m for m, alpha in enumerate(mus.force_alpha))
    f = sum(beta * kappa**n for n, beta in enumerate(mus.force_beta))
    return fbar * p_g_bar - f


def volume(params: PlantParameters, dl: float, p_abs: float) -> float:
    """Eq. (5): V = (sum_j a_j dl^j)(b_0 + b_1 p), m^3."""
    mus = params.muscle
    return sum(a * dl**j for j, a in enumerate(mus.volume_a)) * (mus.volume_b0 + mus.volume_b1 * p_abs)


def volume_partials(params: PlantParameters, dl: float, p_abs: float) -> tuple[float, float]:
    """(dV/dp, dV/ddl) of eq. (5), differentiated term by term: (m^3/Pa, m^2)."""
    mus = params.muscle
    g = sum(a * dl**j for j, a in enumerate(mus.volume_a))
    g1 = sum(j * a * dl ** (j - 1) for j, a in enumerate(mus.volume_a) if j > 0)
    return g * mus.volume_b1, g1 * (mus.volume_b0 + mus.volume_b1 * p_abs)


def pressure_rate(
    params: PlantParameters, phi: float, phi_dot: float, p_abs: float, u: float, left: bool
) -> float:
    """Eq. (6): dp/dt in Pa/s for the input u = R_L T_0 mdot (Pa m^3/s)."""
    n = params.muscle.polytropic_exponent
    dl = contraction(params, phi, left)
    v = volume(params, dl, p_abs)
    dv_dp, dv_ddl = volume_partials(params, dl, p_abs)
    return n / (v + n * dv_dp * p_abs) * (u - dv_ddl * contraction_rate(params, phi, left) * p_abs * phi_dot)


def psi(r: float, b: float) -> float:
    """ISO 6358 flow function of the pressure ratio r = p_down / p_up."""
    if r <= b:
        return 1.0
    return math.sqrt(max(0.0, 1.0 - ((r - b) / (1.0 - b)) ** 2))


def iso6358(params: PlantParameters, conductance: float, p_up: float, p_down: float) -> float:
    """Mass flow from p_up to p_down (p_up >= p_down), kg/s, air at the supply temperature."""
    v, s = params.valve, params.supply
    return (
        conductance
        * v.reference_density
        * p_up
        * math.sqrt(v.reference_temperature / s.temperature)
        * psi(p_down / p_up, v.critical_ratio)
    )


def port_conductances(params: PlantParameters, voltage: float) -> tuple[float, float]:
    """(fill, vent) sonic conductances of the spool at ``voltage``, m^3/(s Pa), leakage included."""
    v = params.valve
    x = (abs(voltage - v.closed_voltage) - v.overlap) / (v.max_voltage - v.closed_voltage - v.overlap)
    x = min(max(x, 0.0), 1.0)
    fill, vent = (x, 0.0) if voltage >= v.closed_voltage else (0.0, x)
    return v.sonic_conductance * max(fill, v.leakage), v.sonic_conductance * max(vent, v.leakage)


def _signed_flow(params: PlantParameters, conductance: float, p1: float, p2: float) -> float:
    return iso6358(params, conductance, p1, p2) if p1 >= p2 else -iso6358(params, conductance, p2, p1)


def valve_mass_flow(params: PlantParameters, voltage: float, p_abs: float) -> float:
    """Net mass flow into a muscle at p_abs through its valve at ``voltage``, kg/s."""
    s = params.supply
    c_fill, c_vent = port_conductances(params, voltage)
    return _signed_flow(params, c_fill, s.supply_pressure, p_abs) - _signed_flow(
        params, c_vent, p_abs, s.exhaust_pressure
    )
