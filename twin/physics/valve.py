"""Proportional valve: ISO 6358 mass flow through a spool valve with overlap and leakage.

One MPYE-type valve per muscle: above the closed voltage it connects the muscle to the supply, below it to
the exhaust. Plain arithmetic only, so the controller can compile the same formulas for its valve inverse.
"""

from __future__ import annotations

import math

from numba.extending import register_jitable


@register_jitable
def flow_function(r: float, b: float) -> float:
    """ISO 6358 Psi(r) for the pressure ratio r = p_down / p_up: 1 when choked (r <= b), else the ellipse."""
    if r <= b:
        return 1.0
    if r >= 1.0:
        return 0.0
    x = (r - b) / (1.0 - b)
    return math.sqrt(1.0 - x * x)


@register_jitable
def iso6358_flow(
    conductance: float, b: float, rho0: float, t_ref: float, p1: float, p2: float, temperature: float
) -> float:
    """Signed mass flow from port 1 to 2, kg/s: mdot = C rho_0 p_up sqrt(T_0 / T_up) Psi(p_down / p_up)."""
    if p1 >= p2:
        return conductance * rho0 * p1 * math.sqrt(t_ref / temperature) * flow_function(p2 / p1, b)
    return -conductance * rho0 * p2 * math.sqrt(t_ref / temperature) * flow_function(p1 / p2, b)


@register_jitable
def opening(voltage: float, closed: float, max_voltage: float, overlap: float) -> tuple[float, float]:
    """Relative openings (fill, vent) in 0..1 of the spool at the given (spool-equivalent) voltage.

    ``C(u) / C_max = sat((|u - u_0| - overlap) / (u_max - u_0 - overlap))``; fill above u_0, vent below.
    """
    stroke = max_voltage - closed - overlap
    x = (abs(voltage - closed) - overlap) / stroke
    x = min(max(x, 0.0), 1.0)
    if voltage >= closed:
        return x, 0.0
    return 0.0, x


@register_jitable
def conductances(
    voltage: float, c_max: float, closed: float, max_voltage: float, overlap: float, leakage: float
) -> tuple[float, float]:
    """Sonic conductances (fill, vent) in m^3/(s Pa); each port leaks at least ``leakage * C_max``."""
    return path_conductances(voltage, c_max, c_max, closed, max_voltage, overlap, leakage)


@register_jitable
def path_conductances(
    voltage: float,
    c_fill_max: float,
    c_vent_max: float,
    closed: float,
    max_voltage: float,
    overlap: float,
    leakage: float,
) -> tuple[float, float]:
    """Sonic conductances (fill, vent) in m^3/(s Pa) of a valve whose paths have their own full-open C.

    Each path opens by :func:`opening` to its own maximum (ISO 6358-1 characterises each flow path) and
    leaks at least ``leakage`` of it.
    """
    fill, vent = opening(voltage, closed, max_voltage, overlap)
    return c_fill_max * max(fill, leakage), c_vent_max * max(vent, leakage)


@register_jitable
def muscle_mass_flow(
    c_fill: float,
    c_vent: float,
    b: float,
    rho0: float,
    t_ref: float,
    p: float,
    supply: float,
    exhaust: float,
    temperature: float,
) -> float:
    """Net mass flow into the muscle at pressure p, kg/s: in from the supply port minus out to the exhaust."""
    return path_mass_flow(c_fill, c_vent, b, b, rho0, t_ref, p, supply, exhaust, temperature)


@register_jitable
def path_mass_flow(
    c_fill: float,
    c_vent: float,
    b_fill: float,
    b_vent: float,
    rho0: float,
    t_ref: float,
    p: float,
    supply: float,
    exhaust: float,
    temperature: float,
) -> float:
    """Net mass flow into the muscle, kg/s, each path with its own critical ratio (ISO 6358-1).

    In from the supply through the filling path (C ``c_fill``, b ``b_fill``) minus out to the exhaust
    through the venting path (``c_vent``, ``b_vent``).
    """
    into = iso6358_flow(c_fill, b_fill, rho0, t_ref, supply, p, temperature)
    out = iso6358_flow(c_vent, b_vent, rho0, t_ref, p, exhaust, temperature)
    return into - out
