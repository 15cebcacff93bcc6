"""Inverse valve characteristic (section IV-B): commanded input + measured pressure -> valve voltage.

The controller's nominal valve (ISO 6358, conductance assumed 10 % low, overlap and leakage of
docs/parameters.md section 4) gives the net flow u = R_L T_0 mdot = C_fill F(p) - C_vent E(p), with F(p)
the filling flow per unit conductance from the supply and E(p) the venting flow per unit conductance to
the exhaust. With both ports at the leakage conductance the valve delivers u_0(p) (the closed-valve flow).
For u >= u_0 the valve fills: the vent port leaks, C_fill = (u + C_leak E) / F and the voltage is u_V =
u_0V + overlap + (u_max_V - u_0V - overlap) C_fill / C_max; below u_0 it vents symmetrically. The voltage
is saturated to 0..10 V. Since C_fill >= C_leak on the filling branch (and likewise venting) the inverse
is exact wherever the flow is deliverable.
"""

from __future__ import annotations

import numba
import numpy as np

from pam_axis.control.model import CMAX, LEAK, OVERLAP, VCLOSED, VMAX, unit_flows


@numba.njit(cache=True)
def valve_voltage(th: np.ndarray, u: float, p: float) -> float:
    """Voltage that makes the nominal valve deliver u (Pa m^3/s) into a muscle at measured pressure p (Pa)."""
    cmax = th[CMAX]
    leak = th[LEAK] * cmax
    closed = th[VCLOSED]
    vmax = th[VMAX]
    stroke = vmax - closed - th[OVERLAP]
    f1, e1 = unit_flows(th, p)  # filling / venting flow per unit conductance
    u0 = leak * f1 - leak * e1
    if u >= u0:
        if not f1 > 0.0:
            return vmax
        c = (u + leak * e1) / f1
        v = closed + th[OVERLAP] + stroke * c / cmax
    else:
        if not e1 > 0.0:
            return 0.0
        c = (leak * f1 - u) / e1
        v = closed - th[OVERLAP] - stroke * c / cmax
    return min(max(v, 0.0), vmax)


@numba.njit(cache=True)
def valve_voltages(th: np.ndarray, u: np.ndarray, p: np.ndarray, out: np.ndarray) -> None:
    """:func:`valve_voltage` element-wise over equally shaped flat arrays."""
    for i in range(u.shape[0]):
        out[i] = valve_voltage(th, u[i], p[i])


def inverse_valve(theta: np.ndarray, u: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Vectorised valve inverse: voltages (V) for commanded inputs u (Pa m^3/s) at pressures p (Pa)."""
    u_arr, p_arr = np.broadcast_arrays(np.asarray(u, float), np.asarray(p, float))
    flat_u = np.ascontiguousarray(u_arr).ravel()
    flat_p = np.ascontiguousarray(p_arr).ravel()
    out = np.empty_like(flat_u)
    valve_voltages(theta, flat_u, flat_p, out)
    return out.reshape(u_arr.shape)
