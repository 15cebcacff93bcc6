"""Friction of the carriage guideways and the rocker pivot (plant only: the controller's observer finds it).

- carriage: Coulomb, tanh-smoothed, F = -F_c tanh(v / v_eps), plus viscous -c v. The viscous part is exactly
  linear, so the builder puts it into the joint damping of ``carriage_slide`` (integrated implicitly by
  MuJoCo);
- pivot: Coulomb, tanh-smoothed, tau = -tau_c tanh(phi_dot / omega_eps).

The Coulomb parts are generalised forces written into ``qfrc_applied`` of the named dofs before each plant
step (explicit in the velocity; the smoothing slopes F_c / v_eps are far below the step's stability limit).
Zero coefficients switch a part off exactly.
"""

from __future__ import annotations

import math

from numba.extending import register_jitable

from pam_axis.twin.params import Friction


@register_jitable
def coulomb(rate: float, level: float, smoothing: float) -> float:
    """Smoothed Coulomb friction -level * tanh(rate / smoothing) (N or N m)."""
    if level == 0.0:
        return 0.0
    return -level * math.tanh(rate / smoothing)


class FrictionModel:
    """The Coulomb friction of carriage and pivot, evaluated from the joint velocities."""

    def __init__(self, friction: Friction) -> None:
        self.carriage_coulomb = friction.carriage_coulomb
        self.carriage_smoothing = friction.carriage_smoothing
        self.pivot_coulomb = friction.pivot_coulomb
        self.pivot_smoothing = friction.pivot_smoothing

    def carriage(self, velocity: float) -> float:
        """Coulomb force on the carriage slide, N."""
        return coulomb(velocity, self.carriage_coulomb, self.carriage_smoothing)

    def pivot(self, rate: float) -> float:
        """Coulomb torque on the rocker hinge, N m."""
        return coulomb(rate, self.pivot_coulomb, self.pivot_smoothing)
