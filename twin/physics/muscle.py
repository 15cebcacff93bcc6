"""Force and volume characteristics of the pneumatic muscle and its pressure dynamics, eq. (5)-(7).

Pressures are ABSOLUTE in Pa and the contraction length dl in m. The datasheet fits are written in relative
contraction kappa and gauge pressure in bar; :func:`force_coefficients` converts them once.

The kernels use plain arithmetic only, so the same source serves the plant (interpreted) and the controller
(compiled with numba). Coefficient tuples are in ascending powers.
"""

from __future__ import annotations

import math

from numba.extending import register_jitable

from pam_axis.twin.params import ATMOSPHERE_PA, BAR, Muscle


def force_coefficients(muscle: Muscle) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """SI coefficients of eq. (7), F = Fbar(dl) p - f(dl), with dl in m and p ABSOLUTE in Pa.

    a_m = s_F alpha_m / (l_M^m 1e5), b_n = s_F beta_n / l_M^n + a_n p_atm (n <= 3): the gauge-to-absolute
    shift, with the force-map scale s_F (``Muscle.force_scale``, 1 for the map as fitted).
    """
    lm, scale = muscle.length, muscle.force_scale
    a = tuple(scale * alpha / (lm**m * BAR) for m, alpha in enumerate(muscle.force_alpha))
    b = [scale * beta / lm**n for n, beta in enumerate(muscle.force_beta)]
    for n, an in enumerate(a):
        b[n] += an * ATMOSPHERE_PA
    return a, tuple(b)


@register_jitable
def poly(c: tuple[float, ...], x: float) -> tuple[float, float, float]:
    """Value, first and second derivative of sum_i c_i x^i (Horner)."""
    p0 = 0.0
    p1 = 0.0
    p2 = 0.0
    for i in range(len(c) - 1, -1, -1):
        p2 = p2 * x + 2.0 * p1
        p1 = p1 * x + p0
        p0 = p0 * x + c[i]
    return p0, p1, p2


@register_jitable
def hysteresis_factor(h: float, rate_scale: float, dl_rate: float) -> float:
    """H = 1 - h tanh(d(dl)/dt / v_h) of the force hysteresis (exactly 1 for h = 0)."""
    if h == 0.0:
        return 1.0
    return 1.0 - h * math.tanh(dl_rate / rate_scale)


@register_jitable
def dahl_step(z: float, dl_step: float, length: float) -> float:
    """Return the Dahl hysteresis state after a contraction step ``dl_step`` (m) from ``z``, exactly.

    dz/d(dl) = (1 - z sgn(d(dl))) / L_h (the Dahl model, rate independent: written in the contraction, not
    in time). Over a monotone step it is solved exactly,
    z_new = s + (z - s) exp(-abs(dl_step) / L_h), s = sgn(dl_step), so z stays in [-1, 1] whatever the step.
    """
    if dl_step == 0.0:
        return z
    s = 1.0 if dl_step > 0.0 else -1.0
    return s + (z - s) * math.exp(-abs(dl_step) / length)


@register_jitable
def dahl_factor(h: float, z: float) -> float:
    """H = 1 - h z of the Dahl force hysteresis (exactly 1 for h = 0)."""
    if h == 0.0:
        return 1.0
    return 1.0 - h * z


@register_jitable
def muscle_force(
    fa: tuple[float, ...], fb: tuple[float, ...], dl: float, p: float
) -> tuple[float, float, float]:
    """Compute the static muscle force of eq. (7) and its partial derivatives.

    Returns
    -------
    tuple[float, float, float]
        (F, dF/ddl, dF/dp) in N, N/m, N/Pa. The polynomial may go negative; a tendon cannot push, so the plant
        clips at F >= 0 and the controller must keep both muscles taut.
    """
    fbar, fbar1, _ = poly(fa, dl)
    f, f1, _ = poly(fb, dl)
    return fbar * p - f, fbar1 * p - f1, fbar


@register_jitable
def volume(
    va: tuple[float, ...], vb0: float, vb1: float, dl: float, p: float
) -> tuple[float, float, float, float, float]:
    """Muscle volume of eq. (5), V = (sum_j a_j dl^j)(b_0 + b_1 p), and its partial derivatives.

    Returns
    -------
    tuple[float, float, float, float, float]
        (V, dV/dp, dV/ddl, d2V/ddl2, d2V/(ddl dp)) in m^3, m^3/Pa, m^2, m, m^2/Pa.
    """
    g, g1, g2 = poly(va, dl)
    h = vb0 + vb1 * p
    return g * h, g * vb1, g1 * h, g2 * h, g1 * vb1


@register_jitable
def pressure_rate(
    va: tuple[float, ...],
    vb0: float,
    vb1: float,
    n: float,
    dl: float,
    dl_rate: float,
    p: float,
    u: float,
) -> float:
    """Pressure dynamics of eq. (6), dp/dt in Pa/s.

    dp/dt = n / (V + n p dV/dp) * (u - dV/ddl * p * d(dl)/dt), with u = R_L T_0 mdot in Pa m^3/s and
    d(dl)/dt = d(dl)/dphi * dphi/dt.
    """
    v, vp, vl, _, _ = volume(va, vb0, vb1, dl, p)
    return n / (v + n * p * vp) * (u - vl * p * dl_rate)
