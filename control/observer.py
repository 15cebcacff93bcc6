"""Reduced-order nonlinear disturbance observer, eq. (30)-(35).

The measurable part of the state is y = [phi, phi_dot]; the disturbance torque tau_U of eq. (1) is modelled as
a constant (tau_U_dot = 0, eq. 30). The estimate is

    tau_U_hat = h^T y + z,   z_dot = Phi(y, tau_U_hat, u) = -h^T f(y, tau_U_hat, u),      (31), (32), (34)

with f = [phi_dot, (tau(phi, p_l, p_r) - tau_U_hat - k(phi, phi_dot)) / J(phi)] and the drive torque from the
MEASURED pressures. For e = tau_U - tau_U_hat this gives e_dot = (h_1 / J(phi)) e (eq. 33-35): the error pole
is h_1 / J(phi), stable for h_1 < 0 (with the paper's tau - tau_U sign convention). With h_1 = -500 N m s the
time constant is J / 500 = 22 ms at the centre and 30 ms at the ends of the stroke; the controller's default
(:class:`pam_axis.control.config.ControllerConfig`) is -800 N m s, 14 ms / 19 ms.

Choice of the phi entry of h. It cancels from the error dynamics (h_0 phi_dot enters tau_U_hat_dot through h^T
y and leaves it through -h^T f), so it does not change the observer in exact arithmetic. We set h_0 = 0: any
other value would only add h_0 (phi - integral of the rate estimate) to the estimate, i.e. a drift between the
encoder angle and the integrated (filtered) velocity estimate.

Discretisation: explicit Euler at the sample time, z_{k+1} = z_k + t_s Phi(y_k, tau_U_hat_k, p_k); the
discrete error obeys e_{k+1} = (1 + t_s h_1 / J) e_k (0.908 at the centre for h_1 = -500, 0.853 for -800).
"""

from __future__ import annotations

import numba
import numpy as np

from pam_axis.control.model import drive_torque, mechanics_terms
from pam_axis.errors import InputError


@numba.njit(cache=True)
def observer_update(
    th: np.ndarray,
    ts: float,
    gain: float,
    z: float,
    phi: float,
    w: float,
    pl: float,
    pr: float,
    gain_phi: float = 0.0,
) -> tuple[float, float]:
    """One observer sample: returns (tau_U_hat at this sample, z of the next sample).

    ``gain_phi`` is the phi entry h_0 of h (0 by default, see the module docstring; the paper: h_0 = h_1).
    """
    jj, _, k, _, _ = mechanics_terms(th, phi, w)
    tau, _, _, _ = drive_torque(th, phi, pl, pr)
    tau_hat = gain_phi * phi + gain * w + z
    z_dot = -gain_phi * w - gain * (tau - tau_hat - k) / jj
    return tau_hat, z + ts * z_dot


@numba.njit(cache=True)
def static_disturbance(th: np.ndarray, phi: float, pl: float, pr: float) -> float:
    """tau_U that holds the model at rest at phi with the given pressures: tau(phi, p) - k(phi, 0), N m."""
    _, _, k, _, _ = mechanics_terms(th, phi, 0.0)
    tau, _, _, _ = drive_torque(th, phi, pl, pr)
    return tau - k


def pole(theta: np.ndarray, gain: float, phi: float) -> float:
    """Continuous error pole h_1 / J(phi) of the observer, 1/s."""
    jj, _, _, _, _ = mechanics_terms(theta, float(phi), 0.0)
    return gain / jj


class DisturbanceObserver:
    """The reduced-order observer of eq. (30)-(35) for one controller.

    Parameters
    ----------
    theta : numpy.ndarray
        Packed control-model parameters.
    sample_time : float
        t_s, s.
    gain : float, optional
        h_1, N m s (must be negative).
    enabled : bool, optional
        When False the estimate is held at 0 (no compensation).
    gain_phi : float, optional
        The phi entry h_0 of h, N m (0: see the module docstring; the paper's h = [h_1, h_1]).
    """

    def __init__(
        self,
        theta: np.ndarray,
        sample_time: float,
        gain: float = -500.0,
        enabled: bool = True,
        gain_phi: float = 0.0,
    ) -> None:
        if not gain < 0.0:
            raise InputError(f"observer gain h_1 = {gain!r} N m s must be negative (error pole h_1 / J)")
        if not sample_time > 0.0:
            raise InputError(f"sample_time = {sample_time!r} s must be > 0")
        self.theta = theta
        self.sample_time = float(sample_time)
        self.gain = float(gain)
        self.enabled = bool(enabled)
        self.gain_phi = float(gain_phi)
        self.z = 0.0
        self.tau_hat = 0.0

    def reset(
        self, phi: float, phi_dot: float, p_left: float, p_right: float, static_init: bool = True
    ) -> None:
        """Start the estimate from the static torque balance at the current reading (or from 0).

        Parameters
        ----------
        phi, phi_dot : float
            Rocker angle (rad) and rate (rad/s) at the start.
        p_left, p_right : float
            Measured absolute muscle pressures, Pa.
        static_init : bool, optional
            Start from the static torque balance (default) instead of 0.
        """
        tau0 = static_disturbance(self.theta, phi, p_left, p_right) if (static_init and self.enabled) else 0.0
        self.tau_hat = tau0
        self.z = tau0 - self.gain * phi_dot - self.gain_phi * phi

    def update(self, phi: float, phi_dot: float, p_left: float, p_right: float) -> float:
        """Estimate at this sample from the measured angle, rate and pressures; advances the state.

        Parameters
        ----------
        phi, phi_dot : float
            Estimated rocker angle (rad) and rate (rad/s) at this sample.
        p_left, p_right : float
            Measured absolute muscle pressures, Pa.
        """
        if not self.enabled:
            self.tau_hat = 0.0
            return 0.0
        self.tau_hat, self.z = observer_update(
            self.theta, self.sample_time, self.gain, self.z, phi, phi_dot, p_left, p_right, self.gain_phi
        )
        return self.tau_hat
