"""Online estimate of the carriage mass m_C from the encoder and the measured pressures (eq. 1).

The carriage enters eq. (1) linearly: J(phi) = m_C g(phi) + J_0 with g = l^2 (1 + tan^2 phi)^2 and
J_0 = J_R + m_A l_A^2, and k(phi, phi_dot) = m_C c(phi, phi_dot) - G(phi) with the centrifugal term
c = 2 l^2 (1 + tan^2 phi)^2 tan(phi) phi_dot^2 = g'(phi) phi_dot^2 / 2 and the rocker's gravity term
G = (m_R l / 2 + m_A l_A) g sin(phi). Since J phi_dd + k = d/dt(J phi_dot) - J' phi_dot^2 / 2 - G, and
g(phi) phi_dot = d/dt Gamma(phi) with Gamma = l^2 (tan phi + tan^3 phi / 3) (the carriage's momentum per kg
in the rocker's coordinate),

    m_C [d^2/dt^2 Gamma(phi) - c] + tau_U = tau(phi, p_l, p_r) + G - J_0 d^2/dt^2 phi.

Both sides pass the same second-order low-pass F = 1 / (T_f s + 1)^2, and the second derivatives are taken
of the filtered ENCODER angle (second differences of the filter output): the inertia term needs neither an
acceleration nor the controller's rate estimate, which is model-predicted and, while the model's mass is
wrong, biased the same way (it would pull the estimate towards the model's mass). The unknown rest tau_U
(friction, force-map error, pressure-sensor offsets) is modelled as d_0 + d_1 tanh(phi_dot / w_s) +
d_2 phi_dot, so the regression is

    y = F[tau + G] - J_0 s^2 F[phi] = theta^T psi,
    psi = [s^2 F[Gamma] - F[c], 1, F[tanh(phi_dot / w_s)], s F[phi]],  theta = [m_C, d_0, d_1, d_2],

solved by recursive least squares with exponential forgetting, written as a Kalman update: the initial
covariance from prior standard deviations of theta, a measurement variance ``noise_std^2`` for what the model
leaves unexplained in the filtered balance (encoder quantisation, pressure noise, the friction's shape; the
filtered residual is correlated over about 2 T_f / t_s samples, so this is larger than its per-sample
variance). d_0 starts at the static torque balance of the first reading (the plant rests there), m_C at the
model's value.

Choices, measured on the twin (18 kg model; 43 kg carriage from the start, or a payload step at rest):

- T_f = 10 ms. While the carriage has moved only a few encoder counts (the first 30-50 ms of a move), the
  second derivative of the filtered angle is noisy, and noise in the regressor biases the estimate low
  (errors in variables); a shorter filter makes that worse, a longer one delays the estimate.
- At the start of the first move the Coulomb friction switches on while the acceleration ramps up: the two
  are told apart only by the prior until the first deceleration. The mass prior (30 kg) is wide against the
  friction's (20 N m), so the estimate reaches the 43 kg within about 60 ms - at the price that an 18 kg
  carriage first reads up to about 24 kg for some tens of milliseconds (the friction taken for inertia).
  The estimate is a bet at that moment (posterior standard deviation about 20 kg at 40 ms): its error matters
  only as far as the acceleration does, so it is largest where it costs least. On a gentle first move (the
  sine scenario: accelerations below 0.3 m/s^2 for 0.4 s) it wanders further, down to about half the mass,
  until the motion excites it.
- A payload step at rest is invisible until the next move; the friction terms are known by then, so the
  prediction error of that move is large and consistent. A change detector (the normalised prediction error
  e^2 / (R + psi^T P psi), low-passed over ``change_time``, above ``change_level``) opens the mass covariance
  to its prior again (and not again for ``change_holdoff``): the estimate follows within about 40 ms, while
  the long memory of the forgetting keeps it accurate (within about 2 % once a stroke has decelerated).

Safeguards, so that the estimate never runs away:

- the update is FROZEN while the motion does not excite the mass: ``|psi_0|`` below ``excitation``
  (constant velocity) or the filtered encoder rate ``|s F[phi]|`` below ``min_rate`` (at rest, where a
  flickering encoder count alone makes ``|psi_0|`` large); neither theta nor the covariance change, so there
  is no covariance wind-up;
- the prediction error is clipped to +- ``max_error`` N m (an encoder glitch or a frozen sensor moves the
  estimate by a bounded amount);
- the covariance trace is bounded (by its initial value), and m_C is projected onto ``bounds``;
- implausible readings hold the update for ``hold_time`` (the filters keep running; the hold outlasts their
  transient of about 6 T_f): a rate estimate that jumps by more than ``max_rate_step`` in one sample (an
  encoder glitch: the rocker cannot accelerate by 50 rad/s^2), or a pressure reading repeated exactly (a
  frozen sensor: the 5 mbar noise never repeats).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from pam_axis.control.model import GRAV, JR, LA, LEV, MA, MC, MR, drive_torque
from pam_axis.errors import InputError
from pam_axis.packed import Layout

N_PARAM = 4
# The raw signals of a sample (columns of the filter state).
_U_GAMMA, _U_C, _U_Y, _U_PHI, _U_TANH = 0, 1, 2, 3, 4
N_SIGNAL = 5
# Rows of the filter state: the two first-order stages, the output one and two samples ago.
_S1, _S2, _OUT1, _OUT2 = 0, 1, 2, 3
N_FILTER_ROWS = 4
#: Settings vector of the kernel (built once per estimator).
OPTIONS = Layout(
    (
        ("sample_time", 1),  # t_s, s
        ("filter_gain", 1),  # beta = 1 - exp(-t_s / T_f) of each first-order stage of F
        ("velocity_scale", 1),  # w_s, rad/s
        ("forgetting", 1),  # lambda
        ("noise_var", 1),  # noise_std^2, (N m)^2
        ("excitation", 1),  # |psi_0| below which the update is frozen
        ("min_rate", 1),  # |s F[phi]| below which the update is frozen, rad/s
        ("max_error", 1),  # clip of the prediction error, N m
        ("max_cov", 1),  # bound of the covariance trace
        ("mass_lo", 1),  # bounds of m_C, kg
        ("mass_hi", 1),
        ("mass_var", 1),  # prior variance of m_C (also after a detected change), kg^2
        ("change_gain", 1),  # gain of the detector's low-pass, 1 - exp(-t_s / change_time)
        ("change_level", 1),
        ("change_holdoff", 1),  # samples
    )
)
O_TS = OPTIONS.offset["sample_time"]
O_BETA = OPTIONS.offset["filter_gain"]
O_WS = OPTIONS.offset["velocity_scale"]
O_FORGET = OPTIONS.offset["forgetting"]
O_NOISE_VAR = OPTIONS.offset["noise_var"]
O_EXCITATION = OPTIONS.offset["excitation"]
O_MIN_RATE = OPTIONS.offset["min_rate"]
O_MAX_ERROR = OPTIONS.offset["max_error"]
O_MAX_COV = OPTIONS.offset["max_cov"]
O_M_LO = OPTIONS.offset["mass_lo"]
O_M_HI = OPTIONS.offset["mass_hi"]
O_MASS_VAR = OPTIONS.offset["mass_var"]
O_CHANGE_GAIN = OPTIONS.offset["change_gain"]
O_CHANGE_LEVEL = OPTIONS.offset["change_level"]
O_CHANGE_HOLDOFF = OPTIONS.offset["change_holdoff"]
N_OPTIONS = OPTIONS.size
#: Change-detector state: low-passed normalised error, hold-off samples left, detected changes.
DETECTOR = Layout((("level", 1), ("holdoff", 1), ("changes", 1)))
D_LEVEL = DETECTOR.offset["level"]
D_HOLDOFF = DETECTOR.offset["holdoff"]
D_CHANGES = DETECTOR.offset["changes"]
N_DETECTOR = DETECTOR.size


@numba.njit(cache=True)
def _signals(th: np.ndarray, phi: float, w: float, pl: float, pr: float, w_s: float, out: np.ndarray) -> None:
    """Write the raw signals of a sample into ``out``: Gamma(phi), c(phi, w), tau + G, phi, tanh(w / w_s)."""
    t = np.tan(phi)
    s = 1.0 + t * t
    l2 = th[LEV] * th[LEV]
    tau, _, _, _ = drive_torque(th, phi, pl, pr)
    out[_U_GAMMA] = l2 * (t + t * t * t / 3.0)
    out[_U_C] = 2.0 * l2 * s * s * t * w * w
    out[_U_Y] = tau + (0.5 * th[MR] * th[LEV] + th[MA] * th[LA]) * th[GRAV] * np.sin(phi)
    out[_U_PHI] = phi
    out[_U_TANH] = np.tanh(w / w_s)


@numba.njit(cache=True)
def mass_filter_reset(
    th: np.ndarray, phi: float, w: float, pl: float, pr: float, w_s: float, filt: np.ndarray
) -> float:
    """Put every filter row at the signals of this reading (no start transient); returns tau + G, N m."""
    u = np.empty(N_SIGNAL)
    _signals(th, phi, w, pl, pr, w_s, u)
    for r in range(N_FILTER_ROWS):
        filt[r, :] = u
    return u[_U_Y]


@numba.njit(cache=True)
def _cov_times(cov: np.ndarray, psi: np.ndarray, pp: np.ndarray) -> float:
    """Write ``cov @ psi`` into ``pp``; return ``psi @ cov @ psi``, the regressor's spread."""
    spread = 0.0
    for i in range(N_PARAM):
        acc = 0.0
        for j in range(N_PARAM):
            acc += cov[i, j] * psi[j]
        pp[i] = acc
        spread += psi[i] * acc
    return spread


@numba.njit(cache=True)
def mass_rls_update(
    th: np.ndarray,
    opts: np.ndarray,
    phi: float,
    w: float,
    pl: float,
    pr: float,
    hold: bool,
    filt: np.ndarray,
    theta: np.ndarray,
    cov: np.ndarray,
    det: np.ndarray,
    row: np.ndarray,
) -> bool:
    """One sample: filters, regression ``row`` = [psi, y] and (when excited) the update of theta, cov, det.

    ``opts`` holds the settings (:data:`OPTIONS`, read through the ``O_*`` offsets), ``det`` the change
    detector's state (:data:`DETECTOR`). psi and y refer to the filter output one sample ago (the centre of
    the second difference). Returns whether the estimate was updated.
    """
    ts = opts[O_TS]
    beta = opts[O_BETA]
    u = np.empty(N_SIGNAL)
    _signals(th, phi, w, pl, pr, opts[O_WS], u)
    for i in range(N_SIGNAL):
        filt[_S1, i] += beta * (u[i] - filt[_S1, i])
        filt[_S2, i] += beta * (filt[_S1, i] - filt[_S2, i])
    now, one, two = filt[_S2], filt[_OUT1], filt[_OUT2]
    inv2 = 1.0 / (ts * ts)
    j0 = th[JR] + th[MA] * th[LA] * th[LA]
    psi = row[:N_PARAM]
    psi[0] = (now[_U_GAMMA] - 2.0 * one[_U_GAMMA] + two[_U_GAMMA]) * inv2 - one[_U_C]
    psi[1] = 1.0
    psi[2] = one[_U_TANH]
    psi[3] = (now[_U_PHI] - two[_U_PHI]) / (2.0 * ts)
    y = one[_U_Y] - j0 * (now[_U_PHI] - 2.0 * one[_U_PHI] + two[_U_PHI]) * inv2
    row[N_PARAM] = y
    filt[_OUT2, :] = filt[_OUT1, :]
    filt[_OUT1, :] = filt[_S2, :]
    if hold or not (abs(psi[0]) >= opts[O_EXCITATION] and abs(psi[3]) >= opts[O_MIN_RATE]):
        return False
    e = y
    for i in range(N_PARAM):
        e -= psi[i] * theta[i]
    e = min(max(e, -opts[O_MAX_ERROR]), opts[O_MAX_ERROR])
    pp = np.zeros(N_PARAM)
    spread = _cov_times(cov, psi, pp)
    # change detection on the normalised prediction error
    det[D_LEVEL] += opts[O_CHANGE_GAIN] * (e * e / (opts[O_NOISE_VAR] + spread) - det[D_LEVEL])
    if det[D_HOLDOFF] > 0.0:
        det[D_HOLDOFF] -= 1.0
    elif det[D_LEVEL] > opts[O_CHANGE_LEVEL]:
        # the mass has changed (a payload): its covariance back to the prior, uncorrelated
        for j in range(N_PARAM):
            cov[0, j] = 0.0
            cov[j, 0] = 0.0
        cov[0, 0] = opts[O_MASS_VAR]
        det[D_LEVEL] = 0.0
        det[D_HOLDOFF] = opts[O_CHANGE_HOLDOFF]
        det[D_CHANGES] += 1.0
        spread = _cov_times(cov, psi, pp)
    lam = opts[O_FORGET]
    den = lam * opts[O_NOISE_VAR] + spread
    for i in range(N_PARAM):
        theta[i] += pp[i] / den * e
    tr = 0.0
    for i in range(N_PARAM):
        for j in range(N_PARAM):
            cov[i, j] = (cov[i, j] - pp[i] * pp[j] / den) / lam
        tr += cov[i, i]
    if tr > opts[O_MAX_COV]:
        k = opts[O_MAX_COV] / tr
        for i in range(N_PARAM):
            for j in range(N_PARAM):
                cov[i, j] *= k
    theta[0] = min(max(theta[0], opts[O_M_LO]), opts[O_M_HI])
    return True


class MassEstimator:
    """RLS estimate of the carriage mass for one controller (see the module docstring).

    Parameters
    ----------
    theta : the controller's packed model parameters (read: geometry, masses; its m_C is the start value).
    sample_time : t_s, s.
    filter_time : T_f of the second-order low-pass F, s.
    forgetting : RLS forgetting factor per excited sample (0 < lambda <= 1).
    excitation : ``|psi_0|`` below which the estimate is frozen, kg-free torque per kg (m^2 rad / s^2).
    min_rate : filtered encoder rate below which the estimate is frozen (at rest), rad/s.
    max_error : clip of the prediction error, N m.
    bounds : (lo, hi) of the mass estimate, kg.
    mass_std : prior standard deviation of m_C, kg (also after a detected change).
    disturbance_std : prior standard deviations of d_0, d_1, d_2 (N m, N m, N m s/rad); d_0 starts at the
        static balance of the first reading.
    noise_std : standard deviation of the filtered torque balance the model leaves unexplained, N m.
    velocity_scale : w_s of the Coulomb regressor tanh(phi_dot / w_s), rad/s.
    change_level, change_time, change_holdoff : change detector: level of the normalised prediction error
        (1 when the model explains the data), its low-pass time constant, s, and the time after a detected
        change in which no other is, s.
    max_rate_step, hold_time : plausibility check of the readings (see the module docstring), rad/s and s.
    """

    def __init__(
        self,
        theta: np.ndarray,
        sample_time: float,
        filter_time: float = 0.01,
        forgetting: float = 0.995,
        excitation: float = 0.05,
        min_rate: float = 0.001,
        max_error: float = 60.0,
        bounds: tuple[float, float] = (5.0, 150.0),
        mass_std: float = 30.0,
        disturbance_std: tuple[float, float, float] = (3.0, 20.0, 20.0),
        noise_std: float = 4.0,
        velocity_scale: float = 0.01,
        change_level: float = 3.0,
        change_time: float = 0.01,
        change_holdoff: float = 0.1,
        max_rate_step: float = 0.1,
        hold_time: float = 0.1,
    ) -> None:
        if not (sample_time > 0.0 and filter_time > 0.0 and change_time > 0.0):
            raise InputError("MassEstimator: sample_time, filter_time and change_time must be > 0")
        if not 0.0 < forgetting <= 1.0:
            raise InputError(f"MassEstimator: forgetting = {forgetting!r} must lie in (0, 1]")
        if not 0.0 < bounds[0] < bounds[1]:
            raise InputError(f"MassEstimator: bounds = {bounds!r} must be 0 < lo < hi")
        stds = (mass_std, noise_std, velocity_scale, *disturbance_std)
        if len(disturbance_std) != N_PARAM - 1 or not min(stds) > 0.0:
            raise InputError(
                "MassEstimator: mass_std, noise_std, velocity_scale and the 3 disturbance_std must be > 0"
            )
        self.theta = theta
        self.sample_time = float(sample_time)
        self.velocity_scale = float(velocity_scale)
        self.bounds = (float(bounds[0]), float(bounds[1]))
        p0 = np.diag([float(mass_std) ** 2] + [float(s) ** 2 for s in disturbance_std])
        self._cov0 = p0
        self._opts = OPTIONS.pack(
            {
                "sample_time": sample_time,
                "filter_gain": 1.0 - math.exp(-sample_time / filter_time),
                "velocity_scale": velocity_scale,
                "forgetting": forgetting,
                "noise_var": float(noise_std) ** 2,
                "excitation": excitation,
                "min_rate": min_rate,
                "max_error": max_error,
                "max_cov": np.trace(p0),
                "mass_lo": self.bounds[0],
                "mass_hi": self.bounds[1],
                "mass_var": p0[0, 0],
                "change_gain": 1.0 - math.exp(-sample_time / change_time),
                "change_level": change_level,
                "change_holdoff": round(change_holdoff / sample_time),
            }
        )
        self.max_rate_step = float(max_rate_step)
        self.hold_samples = round(hold_time / sample_time)
        self.holds = 0
        self._hold = 0
        self._last = (0.0, math.nan, math.nan)
        self.params = np.zeros(N_PARAM)
        self.cov = p0.copy()
        self.filt = np.zeros((N_FILTER_ROWS, N_SIGNAL))
        self.detector = DETECTOR.zeros()
        #: The last regression row: psi (4 entries), then y, N m.
        self.row = np.zeros(N_PARAM + 1)
        #: View of the regressor psi in :attr:`row`.
        self.psi = self.row[:N_PARAM]
        self.updates = 0
        self.mass = float(theta[MC])
        self._m0 = self.mass

    @property
    def changes(self) -> int:
        """Mass changes detected since the reset (each opened the mass covariance again)."""
        return int(self.detector[D_CHANGES])

    def reset(self, phi: float, phi_dot: float, p_left: float, p_right: float) -> None:
        """Start at a reading (the plant at rest): m_C from the model, d_0 from the static balance."""
        y = mass_filter_reset(self.theta, phi, phi_dot, p_left, p_right, self.velocity_scale, self.filt)
        self.params[:] = 0.0
        self.params[0] = self._m0
        self.params[1] = y
        self.cov[:] = self._cov0
        self.detector[:] = 0.0
        self.updates = 0
        self.holds = 0
        self._hold = 0
        self._last = (phi_dot, math.nan, math.nan)
        self.mass = self._m0

    def update(self, phi: float, phi_dot: float, p_left: float, p_right: float) -> float:
        """Take one sample (encoder angle, rate estimate, measured pressures); returns m_C, kg."""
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
            self.theta, self._opts, phi, phi_dot, p_left, p_right, self._hold > 0, self.filt, self.params,
            self.cov, self.detector, self.row,
        ):  # fmt: skip
            self.updates += 1
        self.mass = float(self.params[0])
        return self.mass
