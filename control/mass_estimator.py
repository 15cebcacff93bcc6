"""Online estimate of the carriage mass m_C from the encoder and the measured pressures (eq. 1).

The carriage enters eq. (1) linearly: J(phi) = m_C g(phi) + J_0 with g = l^2 (1 + tan^2 phi)^2 and
J_0 = J_R + m_A l_A^2, and k(phi, phi_dot) = m_C c(phi, phi_dot) - G(phi) with the centrifugal term
c = 2 l^2 (1 + tan^2 phi)^2 tan(phi) phi_dot^2 = g'(phi) phi_dot^2 / 2 and the rocker's gravity term
G = (m_R l / 2 + m_A l_A) g sin(phi). Since J phi_dd + k = d/dt(J phi_dot) - J' phi_dot^2 / 2 - G,

    m_C [d/dt(g phi_dot) - c] + tau_U = tau(phi, p_l, p_r) + G - J_0 d/dt(phi_dot),

which needs no acceleration once both sides pass the same first-order low-pass F = 1 / (T_f s + 1): the
filtered
derivative of q is d/dt F[q] (computed from the filter state). The unknown rest tau_U (friction, force-map
error, pressure-sensor offsets) is modelled as d_0 + d_1 tanh(phi_dot / w_s) + d_2 phi_dot, so the regression
is

    y = F[tau + G] - J_0 d/dt F[phi_dot] = theta^T psi,
    psi = [d/dt F[g phi_dot] - F[c], 1, F[tanh(phi_dot / w_s)], F[phi_dot]],  theta = [m_C, d_0, d_1, d_2],

solved by recursive least squares with exponential forgetting. Safeguards, so that the estimate never runs
away:

- the update is FROZEN while the motion does not excite the mass (|psi_0| below ``excitation``: at rest,
  at constant velocity): neither theta nor the covariance change, so there is no covariance wind-up;
- the prediction error is clipped to +- ``max_error`` N m (an encoder glitch or a frozen sensor moves the
  estimate by a bounded amount);
- the covariance trace is bounded (``max_covariance``), and m_C is projected onto ``bounds``;
- implausible readings hold the update for ``hold_time`` (the filters keep running): a rate estimate that
  jumps by more than ``max_rate_step`` in one sample (an encoder glitch: the rocker cannot accelerate by
  50 rad/s^2), or a pressure reading repeated exactly (a frozen sensor: the 5 mbar noise never repeats);
- during the first ``warmup_time`` of motion only the disturbance terms are fitted (the friction break-away
  at the start of the first move would otherwise be taken for inertia).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from pam_axis.control.model import GRAV, JR, LA, LEV, MA, MC, MR, drive_torque

N_PARAM = 4
# Layout of the filter state vector.
_F_GW, _F_C, _F_Y, _F_W, _F_TANH = 0, 1, 2, 3, 4
N_FILTER = 5


@numba.njit(cache=True)
def _signals(th: np.ndarray, phi: float, w: float, pl: float, pr: float) -> tuple[float, float, float]:
    """(g(phi) phi_dot, c(phi, phi_dot), tau + G) at one sample, with m_C-free g, c."""
    t = np.tan(phi)
    s = 1.0 + t * t
    l2 = th[LEV] * th[LEV]
    g = l2 * s * s
    c = 2.0 * l2 * s * s * t * w * w
    grav = (0.5 * th[MR] * th[LEV] + th[MA] * th[LA]) * th[GRAV] * np.sin(phi)
    tau, _, _, _ = drive_torque(th, phi, pl, pr)
    return g * w, c, tau + grav


@numba.njit(cache=True)
def mass_rls_update(
    th: np.ndarray,
    ts: float,
    phi: float,
    w: float,
    pl: float,
    pr: float,
    filt: np.ndarray,
    theta: np.ndarray,
    cov: np.ndarray,
    beta: float,
    w_s: float,
    forgetting: float,
    excitation: float,
    max_error: float,
    max_covariance: float,
    m_lo: float,
    m_hi: float,
    min_rate: float,
    warmup: bool,
    hold: bool,
    psi: np.ndarray,
) -> bool:
    """One sample: filters, regressor ``psi`` and (when excited) the RLS update of ``theta``, ``cov``.

    Returns whether the estimate was updated.
    """
    gw, c, yraw = _signals(th, phi, w, pl, pr)
    j0 = th[JR] + th[MA] * th[LA] * th[LA]
    f_gw_old = filt[_F_GW]
    f_w_old = filt[_F_W]
    filt[_F_GW] += beta * (gw - filt[_F_GW])
    filt[_F_C] += beta * (c - filt[_F_C])
    filt[_F_Y] += beta * (yraw - filt[_F_Y])
    filt[_F_W] += beta * (w - filt[_F_W])
    filt[_F_TANH] += beta * (np.tanh(w / w_s) - filt[_F_TANH])
    psi[0] = (filt[_F_GW] - f_gw_old) / ts - filt[_F_C]
    psi[1] = 1.0
    psi[2] = filt[_F_TANH]
    psi[3] = filt[_F_W]
    y = filt[_F_Y] - j0 * (filt[_F_W] - f_w_old) / ts
    if hold:
        return False
    moving = abs(w) >= min_rate
    if warmup:
        # the first samples of motion: the disturbance terms only, the mass held (psi_0 known, not fitted)
        if not moving:
            return False
        first = 1
    else:
        if not abs(psi[0]) >= excitation:
            return False
        first = 0
    e = y
    for i in range(N_PARAM):
        e -= psi[i] * theta[i]
    e = min(max(e, -max_error), max_error)
    pp = np.zeros(N_PARAM)
    den = forgetting
    for i in range(first, N_PARAM):
        acc = 0.0
        for j in range(first, N_PARAM):
            acc += cov[i, j] * psi[j]
        pp[i] = acc
        den += psi[i] * acc
    for i in range(first, N_PARAM):
        theta[i] += pp[i] / den * e
    tr = 0.0
    for i in range(first, N_PARAM):
        for j in range(first, N_PARAM):
            cov[i, j] = (cov[i, j] - pp[i] * pp[j] / den) / forgetting
    for i in range(N_PARAM):
        tr += cov[i, i]
    if tr > max_covariance:
        k = max_covariance / tr
        for i in range(N_PARAM):
            for j in range(N_PARAM):
                cov[i, j] *= k
    theta[0] = min(max(theta[0], m_lo), m_hi)
    return True


class MassEstimator:
    """RLS estimate of the carriage mass for one controller (see the module docstring).

    Parameters
    ----------
    theta : the controller's packed model parameters (read: geometry, masses; its m_C is the start value).
    sample_time : t_s, s.
    filter_time : T_f of the low-pass F, s.
    forgetting : RLS forgetting factor per excited sample (0 < lambda <= 1).
    excitation : |psi_0| below which the estimate is frozen, kg-free torque per kg (m^2 rad / s^2).
    max_error : clip of the prediction error, N m.
    bounds : (lo, hi) of the mass estimate, kg.
    mass_std, disturbance_std : initial standard deviations of m_C (kg) and of d_0, d_1, d_2 (N m, N m,
        N m s/rad).
    velocity_scale : w_s of the Coulomb regressor tanh(phi_dot / w_s), rad/s.
    min_rate : |phi_dot| above which a sample counts as motion (for the warm-up), rad/s.
    warmup_time : motion time at the start with the mass held, s.
    max_rate_step, hold_time : plausibility check of the readings (see the module docstring), rad/s and s.
    """

    def __init__(
        self,
        theta: np.ndarray,
        sample_time: float,
        filter_time: float = 0.02,
        forgetting: float = 0.995,
        excitation: float = 0.5,
        max_error: float = 60.0,
        bounds: tuple[float, float] = (5.0, 150.0),
        mass_std: float = 20.0,
        disturbance_std: float = 20.0,
        velocity_scale: float = 0.05,
        min_rate: float = 0.05,
        warmup_time: float = 0.1,
        max_rate_step: float = 0.1,
        hold_time: float = 0.1,
    ) -> None:
        if not (sample_time > 0.0 and filter_time > 0.0):
            raise ValueError("MassEstimator: sample_time and filter_time must be > 0")
        if not 0.0 < forgetting <= 1.0:
            raise ValueError(f"MassEstimator: forgetting = {forgetting!r} must lie in (0, 1]")
        if not 0.0 < bounds[0] < bounds[1]:
            raise ValueError(f"MassEstimator: bounds = {bounds!r} must be 0 < lo < hi")
        self.theta = theta
        self.sample_time = float(sample_time)
        self.beta = 1.0 - math.exp(-sample_time / filter_time)
        self.forgetting = float(forgetting)
        self.excitation = float(excitation)
        self.max_error = float(max_error)
        self.bounds = (float(bounds[0]), float(bounds[1]))
        p0 = np.diag([mass_std**2] + [disturbance_std**2] * (N_PARAM - 1))
        self._cov0 = p0
        self.max_covariance = float(np.trace(p0))
        self.velocity_scale = float(velocity_scale)
        self.min_rate = float(min_rate)
        self.warmup_samples = round(warmup_time / sample_time)
        self.max_rate_step = float(max_rate_step)
        self.hold_samples = round(hold_time / sample_time)
        self.holds = 0
        self._hold = 0
        self._last = (0.0, math.nan, math.nan)
        self.params = np.zeros(N_PARAM)
        self.cov = p0.copy()
        self.filt = np.zeros(N_FILTER)
        self.psi = np.zeros(N_PARAM)
        self.updates = 0
        self.mass = float(theta[MC])
        self._m0 = self.mass

    def reset(self, phi: float, phi_dot: float, p_left: float, p_right: float) -> None:
        """Start at a reading: m_C from the model, the filters at the current signals (no start transient)."""
        self.params[:] = 0.0
        self.params[0] = self._m0
        self.cov[:] = self._cov0
        gw, c, y = _signals(self.theta, phi, phi_dot, p_left, p_right)
        self.filt[:] = (gw, c, y, phi_dot, math.tanh(phi_dot / self.velocity_scale))
        self.updates = 0
        self.holds = 0
        self._hold = 0
        self._last = (phi_dot, math.nan, math.nan)
        self.mass = self._m0

    def update(self, phi: float, phi_dot: float, p_left: float, p_right: float) -> float:
        """One sample from the estimated angle and rate and the measured pressures; returns m_C, kg."""
        implausible = (
            abs(phi_dot - self._last[0]) > self.max_rate_step
            or p_left == self._last[1]
            or p_right == self._last[2]
        )
        self._last = (phi_dot, p_left, p_right)
        if implausible:
            self._hold = self.hold_samples
            self.holds += 1
        elif self._hold > 0:
            self._hold -= 1
        if mass_rls_update(
            self.theta, self.sample_time, phi, phi_dot, p_left, p_right, self.filt, self.params, self.cov,
            self.beta, self.velocity_scale, self.forgetting, self.excitation, self.max_error,
            self.max_covariance, self.bounds[0], self.bounds[1], self.min_rate,
            self.updates < self.warmup_samples, self._hold > 0, self.psi,
        ):  # fmt: skip
            self.updates += 1
        self.mass = float(self.params[0])
        return self.mass
