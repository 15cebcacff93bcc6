"""Friction of the carriage guideways and the rocker pivot (the plant's; the paper's controller has none).

- carriage: Coulomb with a Stribeck term, tanh-smoothed,
  F = -(F_c + F_s exp(-(v / v_s)^2)) tanh(v / v_eps), plus viscous -c v; F_s (``carriage_stribeck``) is the
  excess of the static friction over the Coulomb level, 0 by default (then F = -F_c tanh(v / v_eps)). The
  viscous part is exactly linear, so the builder puts it into the joint damping of ``carriage_slide``
  (integrated implicitly by MuJoCo);
- pivot: Coulomb, tanh-smoothed, tau = -tau_c tanh(phi_dot / omega_eps).

The Coulomb parts are generalised forces that MuJoCo's passive callback adds to ``qfrc_passive`` of the named
dofs in every plant step (:mod:`pam_axis.twin.actuators.callbacks`; explicit in the velocity: the smoothing
slopes
F_c / v_eps are far below the step's stability limit).
Zero coefficients switch a part off exactly.
"""

from __future__ import annotations

import math

from numba.extending import register_jitable


@register_jitable
def coulomb(rate: float, level: float, smoothing: float) -> float:
    """Smoothed Coulomb friction -level * tanh(rate / smoothing) (N or N m)."""
    if level == 0.0:
        return 0.0
    return -level * math.tanh(rate / smoothing)


@register_jitable
def stribeck(rate: float, level: float, excess: float, stribeck_rate: float, smoothing: float) -> float:
    """Smoothed Coulomb friction with a Stribeck term, N.

    -(level + excess exp(-(rate / stribeck_rate)^2)) tanh(rate / smoothing); exactly :func:`coulomb` for
    ``excess = 0``.
    """
    if excess == 0.0:
        return coulomb(rate, level, smoothing)
    x = rate / stribeck_rate
    return -(level + excess * math.exp(-x * x)) * math.tanh(rate / smoothing)
