"""Valve spool dynamics: a second-order (default) or first-order lag from the commanded voltage to the spool.

``Valve.spool_model = "second_order"``: x'' + 2 zeta omega x' + omega^2 x = omega^2 u, with x the spool
position as its equivalent voltage (V), omega = 2 pi f (f = 90 Hz, zeta = 0.7 by default).
``"first_order"``: tau x' + x = u (tau = ``Valve.spool_time_constant``); the second state is then the spool
velocity x' = (u - x) / tau, carried for the same update. The command u is held over one plant step
(zero-order hold inside the control period), so the step is discretised EXACTLY: with A_d = expm(A dt),
computed once, [x - u, v]_{k+1} = A_d [x - u, v]_k (first order: a11 = exp(-dt / tau), a12 = 0,
a21 = -a11 / tau, a22 = 0). Written about the equilibrium (x = u, v = 0), the update has unit
static gain by construction: a spool at rest at its command stays there to the last bit, whatever the rounding
of A_d.
The valve flow of a plant step is evaluated at the spool position in the middle of the step (second-order
accurate in dt), from the exact solution at dt / 2.

The spool travel is physical: it stops at 0 and at the maximum voltage, where the velocity is set to zero. A
spool that ends a step past a stop, or within :data:`END_OF_TRAVEL_TOLERANCE` of the travel from it and not
moving away from it, is at that stop.
The per-step update :func:`spool_step` is plain arithmetic: the Python reference callbacks run it
interpreted, the native ones compiled.
"""

from __future__ import annotations

import math

import numpy as np
from numba.extending import register_jitable
from scipy.linalg import expm

from pam_axis.twin.params import Valve

END_OF_TRAVEL_TOLERANCE = 1e-9
"""Distance from an end stop, as a fraction of the spool travel, within which the spool is at the stop.

For the 0..10 V valve that is 10 nV of spool position: orders of magnitude below any spool clearance or the
valve's own command resolution, and far above the round-off of one update (about 1e-15 of the travel)."""


def _discretise(omega: float, zeta: float, dt: float) -> tuple[float, float, float, float]:
    """(a11, a12, a21, a22) = expm(A dt): the spool lag's exact zero-order-hold step about equilibrium."""
    a = np.array([[0.0, 1.0], [-(omega**2), -2.0 * zeta * omega]])
    ad = expm(a * dt)
    return (float(ad[0, 0]), float(ad[0, 1]), float(ad[1, 0]), float(ad[1, 1]))


def _discretise_first_order(tau: float, dt: float) -> tuple[float, float, float, float]:
    """(a11, a12, a21, a22) of the first-order lag's exact step about equilibrium: x - u decays by a11.

    The velocity after the step is x' = (u - x) / tau = -a11 (x - u)_k / tau; it carries no memory (a12 = a22
    = 0).
    """
    a = math.exp(-dt / tau)
    return (a, 0.0, -a / tau, 0.0)


def discretise(valve: Valve, dt: float) -> tuple[float, float, float, float]:
    """(a11, a12, a21, a22): the exact step about equilibrium of ``valve``'s spool model over ``dt``."""
    if valve.spool_model == "first_order":
        return _discretise_first_order(valve.spool_time_constant, dt)
    return _discretise(2.0 * math.pi * valve.spool_frequency, valve.spool_damping, dt)


class Spool:
    """One valve spool, advanced one plant step at a time.

    Parameters
    ----------
    valve : Valve
        The valve parameters (spool model, its frequency and damping or time constant, closed and maximum
        voltage).
    dt : float
        The plant step, s.
    """

    def __init__(self, valve: Valve, dt: float) -> None:
        self._full = discretise(valve, dt)
        self._half = discretise(valve, 0.5 * dt)
        self._lo = 0.0
        self._hi = valve.max_voltage
        self._stop_tol = END_OF_TRAVEL_TOLERANCE * (self._hi - self._lo)
        self.position = valve.closed_voltage
        self.velocity = 0.0

    @property
    def full_step(self) -> tuple[float, float, float, float]:
        """(a11, a12, a21, a22) of the exact step about equilibrium over one plant step."""
        return self._full

    @property
    def half_step(self) -> tuple[float, float, float, float]:
        """(a11, a12, a21, a22) of the exact step about equilibrium over half a plant step."""
        return self._half

    @property
    def stop_tolerance(self) -> float:
        """Distance from an end stop within which the spool is at the stop, V."""
        return self._stop_tol

    def reset(self, position: float) -> None:
        """Spool at rest at ``position`` (V)."""
        self.position = min(max(position, self._lo), self._hi)
        self.velocity = 0.0

    def advance(self, command: float) -> float:
        """Advance one plant step with ``command`` (V) held; return the mid-step spool position (V)."""
        mid, self.position, self.velocity = spool_step(
            self._full, self._half, self._lo, self._hi, self._stop_tol, self.position, self.velocity, command
        )
        return mid


@register_jitable
def spool_step(
    full: tuple[float, ...],
    half: tuple[float, ...],
    lo: float,
    hi: float,
    stop_tol: float,
    x: float,
    v: float,
    command: float,
) -> tuple[float, float, float]:
    """One exact plant step of the spool from (x, v) with ``command`` held.

    ``full`` and ``half`` are the (a11, a12, a21, a22) of the step about equilibrium and of half of it; the
    travel stops at ``lo`` and ``hi`` (within ``stop_tol`` of a stop and not moving away: at the stop).
    Returns (mid-step position, new position, new velocity), V and V/s.
    """
    e = x - command
    mid = command + (half[0] * e + half[1] * v)
    x_new = command + (full[0] * e + full[1] * v)
    v_new = full[2] * e + full[3] * v
    # at a stop: past it, or within the tolerance of it and not moving away (a spool leaving it is free)
    if x_new < lo or (x_new <= lo + stop_tol and v_new <= 0.0):
        x_new, v_new = lo, 0.0
    elif x_new > hi or (x_new >= hi - stop_tol and v_new >= 0.0):
        x_new, v_new = hi, 0.0
    return min(max(mid, lo), hi), x_new, v_new
