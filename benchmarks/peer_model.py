"""The project's control model, eq. (1)-(7), written as CasADi expressions for the IPOPT peer controller.

The compiled kernels of :mod:`pam_axis.control.model` use ``math``/``numpy`` and cannot be traced by CasADi,
so the same equations are written here symbolically, reading every number from the SAME packed parameter
vector ``NominalModel.theta`` (layout :data:`pam_axis.control.model.LAYOUT`).
``tests/project/test_benchmarks.py``
checks that these expressions equal :func:`pam_axis.control.model.rhs` at random states to 1e-9 relative, so
the peer and the project's controller predict with one model.

States x = [phi, phi_dot, p_l, p_r] (rad, rad/s, Pa absolute), inputs u = [u_l, u_r] = R_L T_0 mdot (Pa
m^3/s), tau_U the disturbance torque (N m) of eq. (1).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np

from pam_axis.control.model import N_INPUT, N_STATE, OFFSET, NominalModel
from pam_axis.twin.physics.kinematics import LEFT, RIGHT


def _theta_slice(theta: np.ndarray, name: str, size: int = 1) -> Any:
    start = OFFSET[name]
    if size == 1:
        return float(theta[start])
    return [float(v) for v in theta[start : start + size]]


def _poly(coeffs: Sequence[float], x: Any) -> Any:
    """sum_i c_i x^i by Horner (ascending coefficients)."""
    out: Any = 0.0
    for c in reversed(coeffs):
        out = out * x + c
    return out


def _dpoly(coeffs: Sequence[float], x: Any) -> Any:
    """d/dx of sum_i c_i x^i."""
    return _poly([i * c for i, c in enumerate(coeffs)][1:], x)


def continuous_rhs(model: NominalModel, x: Any, u: Any, tau_u: Any, carriage_mass: Any = None) -> Any:
    """dx/dt = f(x, u) of eq. (1) and (6) as a CasADi expression (SX or MX).

    Parameters
    ----------
    model : NominalModel
        The controller's nominal model; its ``theta`` supplies every number.
    x : Any
        State [phi, phi_dot, p_l, p_r] (4-vector expression).
    u : Any
        Input [u_l, u_r] (2-vector expression), Pa m^3/s.
    tau_u : Any
        Disturbance torque of eq. (1), N m (scalar expression).
    carriage_mass : Any, optional
        The carriage mass, kg (an expression, e.g. the online estimate as a parameter); default the
        model's.

    Returns
    -------
    Any
        The 4-vector expression [phi_dot, phi_ddot, dp_l/dt, dp_r/dt].
    """
    th = model.theta
    mc, lev = _theta_slice(th, "carriage_mass"), _theta_slice(th, "lever_length")
    if carriage_mass is not None:
        mc = carriage_mass
    mr, jr = _theta_slice(th, "rocker_mass"), _theta_slice(th, "rocker_inertia")
    ma, la = _theta_slice(th, "rod_mass"), _theta_slice(th, "mount_height")
    b, a = _theta_slice(th, "rocker_mount_offset"), _theta_slice(th, "frame_mount_offset")
    grav, lm = _theta_slice(th, "gravity"), _theta_slice(th, "muscle_length")
    fa, fb = _theta_slice(th, "force_a", 4), _theta_slice(th, "force_b", 5)
    va = _theta_slice(th, "volume_a", 4)
    vb0, vb1 = _theta_slice(th, "volume_b0"), _theta_slice(th, "volume_b1")
    n = _theta_slice(th, "polytropic_exponent")

    phi, w = x[0], x[1]
    sin, cos = ca.sin(phi), ca.cos(phi)
    tau: Any = 0.0
    pdot = []
    for side, p, ui in ((LEFT, x[2], u[0]), (RIGHT, x[3], u[1])):
        # Eq. (3)-(4): muscle length, contraction dl = l_M - d and d(dl)/dphi.
        dy = -la * cos + side * b * sin + la
        dz = -la * sin - side * b * cos + side * a
        dy1 = la * sin + side * b * cos
        dz1 = -la * cos + side * b * sin
        d = ca.sqrt(dy * dy + dz * dz)
        dl = lm - d
        dl1 = -(dy * dy1 + dz * dz1) / d
        # Eq. (7) with absolute-pressure coefficients; eq. (2) by virtual work.
        force = _poly(fa, dl) * p - _poly(fb, dl)
        tau = tau + force * dl1
        # Eq. (5)-(6).
        g, g1 = _poly(va, dl), _dpoly(va, dl)
        h = vb0 + vb1 * p
        vol, vol_p, vol_l = g * h, g * vb1, g1 * h
        pdot.append(n / (vol + n * p * vol_p) * (ui - vol_l * p * dl1 * w))
    # Eq. (1).
    tan = ca.tan(phi)
    sec2 = 1.0 + tan * tan
    ml2 = mc * lev * lev
    inertia = ml2 * sec2 * sec2 + jr + ma * la * la
    k = 2.0 * ml2 * sec2 * sec2 * tan * w * w - (0.5 * mr * lev + ma * la) * grav * sin
    return ca.vertcat(w, (tau - tau_u - k) / inertia, pdot[0], pdot[1])


def rhs_function(model: NominalModel) -> ca.Function:
    """CasADi function ``f(x[4], u[2], tau_u) -> dx/dt[4]`` of the continuous control model (SX)."""
    x = ca.SX.sym("x", N_STATE)
    u = ca.SX.sym("u", N_INPUT)
    tau_u = ca.SX.sym("tau_u")
    return ca.Function(
        "rhs", [x, u, tau_u], [continuous_rhs(model, x, u, tau_u)], ["x", "u", "tau_u"], ["xdot"]
    )


def euler_function(model: NominalModel, ts: float, mass_input: bool = False) -> ca.Function:
    """CasADi function ``F(x, u, tau_u) -> x + t_s f(x, u)``: the explicit-Euler model at t_s (eq. 8).

    With ``mass_input`` the carriage mass is a fourth input, ``F(x, u, tau_u, m_c)`` (the online estimate).
    """
    if not ts > 0.0:
        raise ValueError(f"ts = {ts!r} s must be > 0")
    x = ca.SX.sym("x", N_STATE)
    u = ca.SX.sym("u", N_INPUT)
    tau_u = ca.SX.sym("tau_u")
    if mass_input:
        mc = ca.SX.sym("m_c")
        x_next = x + ts * continuous_rhs(model, x, u, tau_u, mc)
        return ca.Function("euler", [x, u, tau_u, mc], [x_next], ["x", "u", "tau_u", "m_c"], ["x_next"])
    x_next = x + ts * continuous_rhs(model, x, u, tau_u)
    return ca.Function("euler", [x, u, tau_u], [x_next], ["x", "u", "tau_u"], ["x_next"])


def _flow_function(r: Any, b: float) -> Any:
    """ISO 6358 Psi(r): 1 when choked (r <= b), the ellipse above, 0 from r = 1 (as the twin's valve)."""
    x = ca.fmin(ca.fmax((r - b) / (1.0 - b), 0.0), 1.0)
    return ca.if_else(r <= b, 1.0, ca.sqrt(1.0 - x * x))


def _iso6358_flow(c: float, b: float, rho0: float, t_ref: float, p1: Any, p2: Any, temp: float) -> Any:
    """Signed mass flow from port 1 to port 2, kg/s (as :func:`pam_axis.twin.physics.valve.iso6358_flow`)."""
    k = c * rho0 * float(np.sqrt(t_ref / temp))
    forward = k * p1 * _flow_function(p2 / p1, b)
    backward = -k * p2 * _flow_function(p1 / p2, b)
    return ca.if_else(p1 >= p2, forward, backward)


def input_bounds_expr(model: NominalModel, p: Any) -> tuple[Any, Any]:
    """(u_min, u_max) the nominal valve delivers at muscle pressure p, as CasADi expressions.

    The same bound as :func:`pam_axis.control.model.input_bounds`, which the project's NMPC projects onto:
    fully venting (fill port leaking) and fully filling (vent port leaking), u = R_L T_0 mdot in Pa m^3/s.
    """
    th = model.theta
    cmax = _theta_slice(th, "sonic_conductance")
    leak = cmax * _theta_slice(th, "leakage")
    b = _theta_slice(th, "critical_ratio")
    rho0, t_ref = _theta_slice(th, "reference_density"), _theta_slice(th, "reference_temperature")
    temp, rt0 = _theta_slice(th, "temperature"), _theta_slice(th, "rt0")
    p_sup, p_exh = _theta_slice(th, "supply_pressure"), _theta_slice(th, "exhaust_pressure")

    def flow(c_fill: float, c_vent: float) -> Any:
        into = _iso6358_flow(c_fill, b, rho0, t_ref, p_sup, p, temp)
        out = _iso6358_flow(c_vent, b, rho0, t_ref, p, p_exh, temp)
        return rt0 * (into - out)

    return flow(leak, cmax), flow(cmax, leak)


def input_bounds_function(model: NominalModel) -> ca.Function:
    """CasADi function ``bounds(p) -> (u_min, u_max)`` of :func:`input_bounds_expr`."""
    p = ca.SX.sym("p")
    lo, hi = input_bounds_expr(model, p)
    return ca.Function("input_bounds", [p], [lo, hi], ["p"], ["u_min", "u_max"])
