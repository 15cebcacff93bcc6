"""Valve spool dynamics: a second-order lag from the commanded voltage to the spool position.

x'' + 2 zeta omega x' + omega^2 x = omega^2 u, with x the spool position as its equivalent voltage (V),
omega = 2 pi f (f = 90 Hz, zeta = 0.7 by default). The command u is held over one plant step (zero-order hold
inside the control period), so the step is discretised EXACTLY: [x, v]_{k+1} = A_d [x, v]_k + B_d u with
A_d = expm(A dt) and B_d = A^-1 (A_d - I) B, computed once. The valve flow of a plant step is evaluated at the
spool position in the middle of the step (second-order accurate in dt), from the exact solution at dt / 2.

The spool travel is physical: it stops at 0 and at the maximum voltage (velocity set to zero there).
The per-step update is plain scalar Python (it runs a few thousand times per simulated second).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm

from pam_axis.twin.params import Valve


def _discretise(omega: float, zeta: float, dt: float) -> tuple[float, float, float, float, float, float]:
    """(a11, a12, a21, a22, b1, b2) of the exact zero-order-hold discretisation over ``dt``."""
    a = np.array([[0.0, 1.0], [-(omega**2), -2.0 * zeta * omega]])
    b = np.array([0.0, omega**2])
    ad = expm(a * dt)
    bd = np.linalg.solve(a, (ad - np.eye(2)) @ b)
    return (float(ad[0, 0]), float(ad[0, 1]), float(ad[1, 0]), float(ad[1, 1]), float(bd[0]), float(bd[1]))


class Spool:
    """One valve spool, advanced one plant step at a time.

    Parameters
    ----------
    valve : the valve parameters (spool frequency and damping, closed and maximum voltage).
    dt : the plant step, s.
    """

    def __init__(self, valve: Valve, dt: float) -> None:
        omega = 2.0 * math.pi * valve.spool_frequency
        self._full = _discretise(omega, valve.spool_damping, dt)
        self._half = _discretise(omega, valve.spool_damping, 0.5 * dt)
        self._lo = 0.0
        self._hi = valve.max_voltage
        self.position = valve.closed_voltage
        self.velocity = 0.0

    def reset(self, position: float) -> None:
        """Spool at rest at ``position`` (V)."""
        self.position = min(max(position, self._lo), self._hi)
        self.velocity = 0.0

    def advance(self, command: float) -> float:
        """Advance one plant step with ``command`` (V) held; return the mid-step spool position (V)."""
        x, v = self.position, self.velocity
        h11, h12, _, _, hb1, _ = self._half
        mid = h11 * x + h12 * v + hb1 * command
        a11, a12, a21, a22, b1, b2 = self._full
        x_new = a11 * x + a12 * v + b1 * command
        v_new = a21 * x + a22 * v + b2 * command
        if x_new < self._lo:
            x_new, v_new = self._lo, 0.0
        elif x_new > self._hi:
            x_new, v_new = self._hi, 0.0
        self.position, self.velocity = x_new, v_new
        return min(max(mid, self._lo), self._hi)
