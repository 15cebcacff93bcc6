"""The paper's controller for one 2 ms sample: estimate -> observer -> NMPC -> valve inverse -> voltages.

The controller sees only :class:`pam_axis.twin.readings.SensorReading` values (encoder position, two measured
pressures) and its own :class:`pam_axis.control.model.NominalModel`. The reference is sampled once, at
construction, on the sample grid t_k = k t_s (plus the horizon padding, the end held); per sample the compiled
NMPC kernel computes the end point x_d(t_k + T_P) and u_d with the current disturbance estimate. The
controller's clock is the reading's time stamp: sample k uses the reference at t = k t_s,
k = round(reading.t / t_s).
"""

from __future__ import annotations

import math
import operator
import time
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol

import numba
import numpy as np

from pam_axis import _kernel_cache
from pam_axis.control.config import ControllerConfig
from pam_axis.control.estimator import VelocityEstimator
from pam_axis.control.flatness import REF_COLUMNS, flat_grid, reference_grid
from pam_axis.control.mass_estimator import MassEstimator
from pam_axis.control.model import MC, NominalModel, model_acceleration
from pam_axis.control.nmpc import INFO, JAC_EXACT, JAC_FD, NmpcOptions, nmpc_track_step, work_size
from pam_axis.control.observer import DisturbanceObserver
from pam_axis.control.valve_inverse import valve_voltage
from pam_axis.errors import InputError
from pam_axis.packed import Layout
from pam_axis.twin.readings import SensorReading

#: The info entries a sample's :class:`StepInfo` reads, by name, in the order :meth:`Controller.step` takes
#: them: cost before and after, step width, halvings, fallback solves, active inputs. A controller's
#: ``Controller.info_layout`` names the entries its NMPC writes; those it does not have read 0.
STEP_STATISTICS = ("cost0", "cost1", "eta", "halvings", "fallbacks", "active")


def info_reader(layout: Layout) -> operator.itemgetter:
    """Return a reader of :data:`STEP_STATISTICS` from an info vector of ``layout`` (as a list).

    The reader takes the vector's list with one 0.0 appended (``info.tolist() + [0.0]``): a statistic
    ``layout`` does not have reads that 0.0.

    Parameters
    ----------
    layout : Layout
        The info layout of a controller's NMPC.

    Returns
    -------
    operator.itemgetter
        Maps the list to the tuple of :data:`STEP_STATISTICS`.
    """
    return operator.itemgetter(*(layout.offset.get(name, layout.size) for name in STEP_STATISTICS))


@numba.njit(cache=True)
def sample_outputs(
    th: np.ndarray, ul: float, ur: float, pl: float, pr: float, phi: float, w: float, tau_u: float
) -> tuple[float, float, float]:
    """Finish a sample in one call: valve voltages for u_l, u_r at the measured pressures, and phi_dd.

    Returns (v_left, v_right, phi_dd): :func:`pam_axis.control.valve_inverse.valve_voltage` of each side and
    :func:`pam_axis.control.model.model_acceleration` at the estimated state (for the velocity estimate's
    prediction over the next sample).
    """
    vl = valve_voltage(th, ul, pl)
    vr = valve_voltage(th, ur, pr)
    return vl, vr, model_acceleration(th, phi, w, pl, pr, tau_u)


#: The compile unit (:func:`pam_axis._kernel_cache.compile_lock`) of the kernels a sample runs besides the
#: NMPC: observer, valve inverse, model acceleration, mass estimator (:func:`warm_up_sample_kernels`).
SAMPLE_UNIT = "control-sample"


def warm_up_sample_kernels(
    theta: np.ndarray,
    sample_time: float,
    observer_gain: float,
    mass_estimation: bool,
    phi: float,
    p_left: float,
    p_right: float,
) -> None:
    """Run the kernels of a sample besides the NMPC once on scratch objects: compile them or load the cache.

    Parameters
    ----------
    theta : numpy.ndarray
        Packed model parameters (:data:`pam_axis.control.model.LAYOUT`); read only.
    sample_time : float
        t_s, s.
    observer_gain : float
        h_1 of the observer, N m s (< 0).
    mass_estimation : bool
        Also the online mass estimator's kernels.
    phi, p_left, p_right : float
        A state to run them at: rad, Pa, Pa.
    """
    sample_outputs(theta, 0.0, 0.0, p_left, p_right, phi, 0.0, 0.0)
    observer = DisturbanceObserver(theta, sample_time, observer_gain)
    observer.reset(phi, 0.0, p_left, p_right)  # reset's kernels too: nothing compiles at sample 0
    observer.update(phi, 0.0, p_left, p_right)
    if mass_estimation:
        estimator = MassEstimator(theta.copy(), sample_time)
        estimator.reset(phi, 0.0, p_left, p_right)
        estimator.update(phi, 0.0, p_left, p_right)


class ReferenceLike(Protocol):
    """What the controller needs of a reference (:class:`pam_axis.control.trajectory.Reference`)."""

    duration: float

    def sample(self, t: np.ndarray) -> dict[str, np.ndarray]: ...


@dataclass(slots=True)
class StepInfo:
    """What one controller sample did (SI): a record, written once per sample (not frozen: cheaper to make).

    Attributes
    ----------
    t : float
        Sample time, s.
    k : int
        Reference grid index.
    phi, phi_dot : float
        Estimated rocker angle and rate, rad, rad/s.
    tau_u_hat : float
        Observer's disturbance torque, N m.
    u_left, u_right : float
        Applied inputs R_L T_0 mdot, Pa m^3/s.
    v_left, v_right : float
        Valve voltages, V.
    cost_before, cost_after : float
        Weighted end-point cost ``0.5 |W e_M|^2`` before / after the Newton step.
    eta : float
        Accepted Armijo step width (0: no candidate decreased the cost, inputs kept).
    halvings : int
        Halvings of the last line search (0 for a method without one).
    fallbacks : int
        Damped (fallback) solves of S in this sample (0 for a method without them).
    active : int
        Inputs held at a valve bound and removed from the step.
    nmpc_time_s : float
        Wall time of the NMPC kernel (end point, prediction, Jacobian, Cholesky, Armijo, shift).
    step_time_s : float
        Wall time of the whole sample.
    carriage_mass : float
        The carriage mass in the control model, kg (the online estimate when it is on).
    """

    t: float
    k: int
    phi: float
    phi_dot: float
    tau_u_hat: float
    u_left: float
    u_right: float
    v_left: float
    v_right: float
    cost_before: float
    cost_after: float
    eta: float
    halvings: int
    fallbacks: int
    active: int
    nmpc_time_s: float
    step_time_s: float
    carriage_mass: float = math.nan


@dataclass
class _Stats:
    steps: int = 0
    cholesky_fallbacks: int = 0
    line_search_failures: int = 0
    halvings: int = 0
    active_inputs: int = 0
    restarts: int = 0


class Controller:
    """NMPC with flatness-based warm start, disturbance observer and valve inverse (paper sections III-IV).

    Parameters
    ----------
    config : ControllerConfig
        Controller settings.
    reference : ReferenceLike
        The planned trajectory (``duration`` and ``sample(t)`` with the fields of
        :data:`pam_axis.control.flatness.REF_COLUMNS`).
    model : NominalModel, optional
        The controller's model; default
        :meth:`NominalModel.nominal <pam_axis.control.model.NominalModel.nominal>`.

    Attributes
    ----------
    info_layout : Layout
        The statistics the NMPC of this class writes per sample (:data:`pam_axis.control.nmpc.INFO` here; a
        subclass with another NMPC names its own). :meth:`step` reads :data:`STEP_STATISTICS` through it.
    """

    info_layout: ClassVar[Layout] = INFO

    def __init__(
        self, config: ControllerConfig, reference: ReferenceLike, model: NominalModel | None = None
    ) -> None:
        self.config = config
        self.reference = reference
        self.model = model if model is not None else NominalModel.nominal()
        #: The controller's own copy of the model parameters (the online mass estimate writes into it).
        self.theta = self.model.theta.copy()
        th = self.theta
        ts, m = config.sample_time, config.horizon
        duration = float(reference.duration)
        if not (math.isfinite(duration) and duration >= 0.0):
            raise InputError(f"reference duration = {duration!r} s must be finite and >= 0")
        n = math.ceil(duration / ts) + m + 2
        t = np.minimum(np.arange(n) * ts, duration)
        self._grid = reference_grid(reference.sample(t))
        self._n_grid = self._grid.shape[0]
        self._ts = float(ts)
        self._velocity_prediction = float(config.velocity_prediction)
        self._xd0 = np.empty((n, 4))
        self._ud0 = np.empty((n, 2))
        flat_grid(th, self._grid, 0.0, self._xd0, self._ud0)
        self._weights = 1.0 / np.asarray(config.error_scales, dtype=float)
        self._u_scale = np.full(2, config.input_scale)
        self._jac_mode = JAC_FD if config.jacobian == "fd" else JAC_EXACT
        # the plain tuple of the options: typed on numba's fast path at each call (see NmpcOptions)
        self._options = tuple(
            NmpcOptions(
                float(config.sample_time),
                self._weights,
                self._u_scale,
                int(config.iterations),
                int(config.max_halvings),
                float(config.armijo_sigma),
                float(config.cond_max),
                bool(config.project_inputs),
                self._jac_mode,
            )
        )
        self._u = np.zeros((m, 2))
        self._work = np.zeros(work_size(m))
        self._info = self.info_layout.zeros()
        self._read_info = info_reader(self.info_layout)
        self._x0 = np.zeros(4)
        self._u_applied = np.zeros(2)
        self.estimator = VelocityEstimator(
            self.model.params.mechanics.lever_length, ts, config.velocity_filter
        )
        self.observer = DisturbanceObserver(
            th,
            ts,
            config.observer_gain,
            config.observer,
            config.observer_gain if config.observer_phi_gain else 0.0,
        )
        self.mass_estimator = (
            MassEstimator(
                th,
                ts,
                forgetting=config.mass_forgetting,
                excitation=config.mass_excitation,
                bounds=config.mass_bounds,
            )
            if config.mass_estimation
            else None
        )
        self._stats = _Stats()
        self.last: StepInfo | None = None
        self._is_reset = False
        self._acc = 0.0
        self._warm_up()

    def _warm_up(self) -> None:
        """Run every compiled kernel once on scratch copies (compile or load the cache before sample 0)."""
        th, cfg = self.theta, self.config
        x0 = self._xd0[0].copy()
        self._warm_up_nmpc(x0, np.repeat(self._ud0[:1], cfg.horizon, axis=0))
        phi, p_left, p_right = float(x0[0]), float(x0[2]), float(x0[3])
        # a cold start may be compiling these in a background process (pam_axis.control.background): the lock
        # waits for it, then they load from the cache
        with _kernel_cache.compile_lock(SAMPLE_UNIT):
            warm_up_sample_kernels(
                th, cfg.sample_time, cfg.observer_gain, cfg.mass_estimation, phi, p_left, p_right
            )
        lever = self.model.params.mechanics.lever_length
        VelocityEstimator(lever, cfg.sample_time, cfg.velocity_filter).reset(0.0)

    def _warm_up_nmpc(self, x0: np.ndarray, u: np.ndarray) -> None:
        """Run the NMPC kernel of this method once on scratch copies; a subclass warms its own instead.

        Parameters
        ----------
        x0 : numpy.ndarray
            A state to start from, (4,).
        u : numpy.ndarray
            An input sequence to start from, (M, 2); overwritten.
        """
        nmpc_track_step(
            self.theta,
            self._options,
            x0,
            0.0,
            u,
            self._grid,
            0,
            np.zeros_like(self._work),
            self.info_layout.zeros(),
            np.zeros(2),
        )

    @property
    def grid(self) -> np.ndarray:
        """Return the sampled reference, a read-only view.

        Rows t_k = k t_s, columns :data:`~pam_axis.control.flatness.REF_COLUMNS`.
        """
        v = self._grid.view()
        v.setflags(write=False)
        return v

    @property
    def input_sequence(self) -> np.ndarray:
        """Copy of the current predicted input sequence u_{k,M} (M, 2), Pa m^3/s."""
        return self._u.copy()

    @property
    def stats(self) -> dict[str, Any]:
        """Counters since reset.

        steps, cholesky_fallbacks, line_search_failures, mean_halvings, active_inputs (inputs held at a
        valve bound, summed over samples), restarts (non-finite steps).
        """
        s = self._stats
        return {
            "steps": s.steps,
            "cholesky_fallbacks": s.cholesky_fallbacks,
            "line_search_failures": s.line_search_failures,
            "mean_halvings": s.halvings / s.steps if s.steps else 0.0,
            "active_inputs": s.active_inputs,
            "restarts": s.restarts,
        }

    def _index(self, t: float) -> int:
        k = round(t / self._ts)
        return 0 if k < 0 else (k if k < self._n_grid else self._n_grid - 1)

    def _restart_sequence(self, k: int, tau_u: float) -> None:
        """u_{k,M} = u_d(t_k .. t_{k+M-1}) by the flatness inverse with the disturbance estimate tau_u."""
        n, m = self._grid.shape[0], self.config.horizon
        rows = np.minimum(np.arange(k, k + m), n - 1)
        xd = np.empty((m, 4))
        flat_grid(self.theta, self._grid[rows], tau_u, xd, self._u)

    def reset(self, reading: SensorReading) -> None:
        """Start at a reading (plant at rest): estimator, observer, and u_{k,M} from the flatness inverse.

        Parameters
        ----------
        reading : SensorReading
            The first reading; the plant is at rest there.
        """
        self.estimator.reset(reading.z)
        phi = self.estimator.phi
        if self.mass_estimator is not None:
            self.mass_estimator.reset(phi, 0.0, reading.p_left, reading.p_right)
            self.theta[MC] = self.mass_estimator.mass
        self.observer.reset(phi, 0.0, reading.p_left, reading.p_right)
        self._restart_sequence(self._index(reading.t), self.observer.tau_hat)
        self._stats = _Stats()
        self.last = None
        self._acc = 0.0
        self._is_reset = True

    def nmpc_step(self, x0: np.ndarray, tau_hat: float, k: int) -> tuple[float, float]:
        """Compute the NMPC part of a sample: from the estimated x0 and tau_U_hat at sample k to the input.

        Fills ``self._info`` (the statistics of ``info_layout``) and returns (u_left, u_right), Pa m^3/s. A
        subclass may replace it to close the same estimator, observer and valve inverse around another NMPC
        (the extension point for other NMPC solvers; ``benchmarks/peer_controller.py`` uses it).

        Parameters
        ----------
        x0 : numpy.ndarray
            The estimated state [phi, phi_dot, p_l, p_r] at this sample.
        tau_hat : float
            The observer's disturbance estimate tau_U_hat, N m.
        k : int
            The sample index (t = k t_s).
        """
        nmpc_track_step(
            self.theta, self._options, x0, tau_hat, self._u, self._grid, k, self._work, self._info,
            self._u_applied,
        )  # fmt: skip
        ul, ur = self._u_applied.tolist()
        return ul, ur

    def step(self, reading: SensorReading) -> tuple[float, float]:
        """One sample: returns the valve voltages (v_left, v_right), 0..10 V.

        Parameters
        ----------
        reading : SensorReading
            What the encoder and the pressure sensors read at this sample.
        """
        t_start = time.perf_counter()
        if not self._is_reset:
            raise RuntimeError("Controller.step called before Controller.reset(reading)")
        z, p_left, p_right = reading.z, reading.p_left, reading.p_right
        if not (math.isfinite(z) and math.isfinite(p_left) and math.isfinite(p_right)):
            raise InputError(f"t = {reading.t:.4f} s: non-finite sensor reading {reading!r}")
        th = self.theta
        phi, w = self.estimator.update(z, self._acc)
        tau_hat = self.observer.update(phi, w, p_left, p_right)
        if self.mass_estimator is not None:
            th[MC] = self.mass_estimator.update(phi, w, p_left, p_right)
        x0 = self._x0
        x0[0], x0[1], x0[2], x0[3] = phi, w, p_left, p_right
        k = self._index(reading.t)
        t_nmpc = time.perf_counter()
        ul, ur = self.nmpc_step(x0, tau_hat, k)
        nmpc_time = time.perf_counter() - t_nmpc
        if not (math.isfinite(ul) and math.isfinite(ur)):
            # numerical breakdown of the step: restart the sequence from the flatness inverse, hold u_d now
            self._restart_sequence(k, tau_hat)
            ul, ur = float(self._u[0, 0]), float(self._u[0, 1])
            self._stats.restarts += 1
        vl, vr, acc = sample_outputs(th, ul, ur, p_left, p_right, phi, w, tau_hat)
        if self._velocity_prediction:
            self._acc = self._velocity_prediction * acc
        info = self._info.tolist()  # Python floats
        info.append(0.0)  # what this method's info layout does not have reads 0
        cost0, cost1, eta, halv, fb, act = self._read_info(info)
        halv, fb, act = int(halv), int(fb), int(act)
        s = self._stats
        s.steps += 1
        s.cholesky_fallbacks += fb
        s.line_search_failures += eta == 0.0
        s.halvings += halv
        s.active_inputs += act
        # positional, in the order of the fields (a third of the keyword call's cost)
        self.last = StepInfo(
            reading.t, k, phi, w, tau_hat, ul, ur, vl, vr, cost0, cost1, eta, halv, fb, act, nmpc_time,
            time.perf_counter() - t_start, th.item(MC),
        )  # fmt: skip
        return vl, vr


__all__ = ["REF_COLUMNS", "Controller", "ControllerConfig", "StepInfo"]
