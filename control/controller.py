"""The paper's controller for one 2 ms sample: estimate -> observer -> NMPC -> valve inverse -> voltages.

The controller sees only :class:`twin.readings.SensorReading` values (encoder position, two measured
pressures) and its own :class:`control.model.NominalModel`. The reference is sampled once, at construction, on
the sample grid t_k = k t_s (plus the horizon padding, the end held); per sample the compiled NMPC kernel
computes the end point x_d(t_k + T_P) and u_d with the current disturbance estimate. The controller's clock is
the reading's time stamp: sample k uses the reference at t = k t_s, k = round(reading.t / t_s).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from control.estimator import VelocityEstimator
from control.flatness import REF_COLUMNS, flat_grid, reference_grid
from control.model import NominalModel, model_acceleration
from control.nmpc import (
    INFO_ACTIVE,
    INFO_COST0,
    INFO_COST1,
    INFO_ETA,
    INFO_FALLBACK,
    INFO_HALVINGS,
    INFO_SIZE,
    JAC_EXACT,
    JAC_FD,
    nmpc_track_step,
    work_size,
)
from control.observer import DisturbanceObserver
from control.valve_inverse import valve_voltage
from twin.readings import SensorReading


class ReferenceLike(Protocol):
    """What the controller needs of a reference (:class:`control.trajectory.Reference`)."""

    duration: float

    def sample(self, t: np.ndarray) -> dict[str, np.ndarray]: ...


@dataclass(frozen=True)
class ControllerConfig:
    """Settings of the controller (SI).

    Attributes
    ----------
    sample_time : t_s, s.
    horizon : M; T_P = M t_s (eq. 9).
    iterations : Newton iterations per sample (the paper: 1).
    observer : disturbance observer and its compensation on/off.
    observer_gain : h_1, N m s (negative; parameters.md advises -300..-1000). Default -800 (error time
        constant J / 800 = 14 ms at the centre): on the twin's paper trajectory it gave steady errors of
        0.12 mm (18 kg) and 0.15 mm (43 kg) against 0.17 mm and 0.24 mm with -500.
    max_halvings : Armijo halvings of eta from 1.
    armijo_sigma : sufficient-decrease constant of the Armijo test.
    cond_max : bound on the Cholesky condition estimate of S beyond which the damped fallback is used.
    input_scale : u scaling inside the NMPC, Pa m^3/s (inputs of order one).
    error_scales : per-state scales of e_M (rad, rad/s, Pa, Pa); the weights are their inverses (default
        1 mrad, 10 mrad/s, 0.1 bar, 0.1 bar).
    project_inputs : project inputs onto what the nominal valve can deliver (input constraints).
    velocity_filter : weight alpha of the new sample in the rate low-pass. Default 0.5: with the
        model-predicted rate the filter does not need to be slower to reject the encoder quantisation.
    velocity_prediction : weight (0..1) of the model's acceleration (drive torque from the measured pressures,
        observer's tau_U) used to predict the rate inside the low-pass (:mod:`control.estimator`); 0: plain
        low-pass.
    jacobian : ``"exact"`` (analytic A_i, B_i) or ``"fd"`` (finite differences, the paper's numerical
        variant).
    """

    sample_time: float = 0.002
    horizon: int = 75
    iterations: int = 1
    observer: bool = True
    observer_gain: float = -800.0
    max_halvings: int = 6
    armijo_sigma: float = 1e-4
    cond_max: float = 1e12
    input_scale: float = 1000.0
    error_scales: tuple[float, float, float, float] = (1e-3, 1e-2, 1e4, 1e4)
    project_inputs: bool = True
    velocity_filter: float = 0.5
    velocity_prediction: float = 1.0
    jacobian: str = "exact"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.sample_time) and self.sample_time > 0.0):
            raise ValueError(f"ControllerConfig.sample_time = {self.sample_time!r} s must be > 0")
        if not (isinstance(self.horizon, int) and self.horizon >= 2):
            raise ValueError(f"ControllerConfig.horizon = {self.horizon!r} must be an integer >= 2")
        if not (isinstance(self.iterations, int) and self.iterations >= 1):
            raise ValueError(f"ControllerConfig.iterations = {self.iterations!r} must be an integer >= 1")
        if not self.observer_gain < 0.0:
            raise ValueError(
                f"ControllerConfig.observer_gain = {self.observer_gain!r} N m s must be negative"
            )
        if not (isinstance(self.max_halvings, int) and self.max_halvings >= 0):
            raise ValueError(f"ControllerConfig.max_halvings = {self.max_halvings!r} must be an integer >= 0")
        if not 0.0 < self.armijo_sigma < 0.5:
            raise ValueError(f"ControllerConfig.armijo_sigma = {self.armijo_sigma!r} must lie in (0, 0.5)")
        if not self.cond_max > 1.0:
            raise ValueError(f"ControllerConfig.cond_max = {self.cond_max!r} must be > 1")
        if not self.input_scale > 0.0:
            raise ValueError(f"ControllerConfig.input_scale = {self.input_scale!r} must be > 0")
        if len(self.error_scales) != 4 or not all(s > 0.0 for s in self.error_scales):
            raise ValueError(
                f"ControllerConfig.error_scales = {self.error_scales!r} must be 4 positive scales"
            )
        if not 0.0 < self.velocity_filter <= 1.0:
            raise ValueError(
                f"ControllerConfig.velocity_filter = {self.velocity_filter!r} must lie in (0, 1]"
            )
        if not 0.0 <= self.velocity_prediction <= 1.0:
            raise ValueError(
                f"ControllerConfig.velocity_prediction = {self.velocity_prediction!r} must lie in [0, 1]"
            )
        if self.jacobian not in ("exact", "fd"):
            raise ValueError(f"ControllerConfig.jacobian = {self.jacobian!r} is not one of 'exact', 'fd'")

    @property
    def prediction_horizon(self) -> float:
        """T_P = M t_s, s."""
        return self.horizon * self.sample_time


@dataclass(frozen=True)
class StepInfo:
    """What one controller sample did (SI).

    Attributes
    ----------
    t : sample time, s.
    k : reference grid index.
    phi, phi_dot : estimated rocker angle and rate, rad, rad/s.
    tau_u_hat : observer's disturbance torque, N m.
    u_left, u_right : applied inputs R_L T_0 mdot, Pa m^3/s.
    v_left, v_right : valve voltages, V.
    cost_before, cost_after : weighted end-point cost 0.5 |W e_M|^2 before / after the Newton step.
    eta : accepted Armijo step width (0: no candidate decreased the cost, inputs kept).
    halvings : halvings of the last line search.
    fallbacks : damped (fallback) solves of S in this sample.
    active : inputs held at a valve bound and removed from the step.
    nmpc_time_s : wall time of the NMPC kernel (end point, rollout, Jacobian, Cholesky, Armijo, shift).
    step_time_s : wall time of the whole sample.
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
    config : controller settings.
    reference : the planned trajectory (``duration`` and ``sample(t)`` with the fields of
        :data:`control.flatness.REF_COLUMNS`).
    model : the controller's model; default :meth:`NominalModel.nominal`.
    """

    def __init__(
        self, config: ControllerConfig, reference: ReferenceLike, model: NominalModel | None = None
    ) -> None:
        self.config = config
        self.reference = reference
        self.model = model if model is not None else NominalModel.nominal()
        th = self.model.theta
        ts, m = config.sample_time, config.horizon
        duration = float(reference.duration)
        if not (math.isfinite(duration) and duration >= 0.0):
            raise ValueError(f"reference duration = {duration!r} s must be finite and >= 0")
        n = math.ceil(duration / ts) + m + 2
        t = np.minimum(np.arange(n) * ts, duration)
        self._grid = reference_grid(reference.sample(t))
        self._xd0 = np.empty((n, 4))
        self._ud0 = np.empty((n, 2))
        flat_grid(th, self._grid, 0.0, self._xd0, self._ud0)
        self._weights = 1.0 / np.asarray(config.error_scales, dtype=float)
        self._u_scale = np.full(2, config.input_scale)
        self._jac_mode = JAC_FD if config.jacobian == "fd" else JAC_EXACT
        self._u = np.zeros((m, 2))
        self._work = np.zeros(work_size(m))
        self._info = np.zeros(INFO_SIZE)
        self._x0 = np.zeros(4)
        self._u_applied = np.zeros(2)
        self.estimator = VelocityEstimator(
            self.model.params.mechanics.lever_length, ts, config.velocity_filter
        )
        self.observer = DisturbanceObserver(th, ts, config.observer_gain, config.observer)
        self._stats = _Stats()
        self.last: StepInfo | None = None
        self._is_reset = False
        self._acc = 0.0
        self._warm_up()

    def _warm_up(self) -> None:
        """Run every compiled kernel once on scratch copies (compile or load the cache before sample 0)."""
        th, cfg = self.model.theta, self.config
        x0 = self._xd0[0].copy()
        u = np.repeat(self._ud0[:1], cfg.horizon, axis=0)
        nmpc_track_step(
            th,
            cfg.sample_time,
            x0,
            0.0,
            u,
            self._grid,
            0,
            self._weights,
            self._u_scale,
            cfg.iterations,
            cfg.max_halvings,
            cfg.armijo_sigma,
            cfg.cond_max,
            cfg.project_inputs,
            self._jac_mode,
            np.zeros_like(self._work),
            np.zeros(INFO_SIZE),
            np.zeros(2),
        )
        valve_voltage(th, 0.0, float(x0[2]))
        DisturbanceObserver(th, cfg.sample_time, cfg.observer_gain).update(
            float(x0[0]), 0.0, float(x0[2]), float(x0[3])
        )

    @property
    def grid(self) -> np.ndarray:
        """The sampled reference (rows t_k = k t_s, columns :data:`REF_COLUMNS`); read-only view."""
        v = self._grid.view()
        v.setflags(write=False)
        return v

    @property
    def input_sequence(self) -> np.ndarray:
        """Copy of the current predicted input sequence u_{k,M} (M, 2), Pa m^3/s."""
        return self._u.copy()

    @property
    def stats(self) -> dict[str, Any]:
        """Counters since reset: steps, cholesky_fallbacks, line_search_failures, mean_halvings,
        active_inputs (inputs held at a valve bound, summed over samples), restarts (non-finite steps)."""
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
        k = round(t / self.config.sample_time)
        return min(max(k, 0), self._grid.shape[0] - 1)

    def _restart_sequence(self, k: int, tau_u: float) -> None:
        """u_{k,M} = u_d(t_k .. t_{k+M-1}) by the flatness inverse with the disturbance estimate tau_u."""
        n, m = self._grid.shape[0], self.config.horizon
        rows = np.minimum(np.arange(k, k + m), n - 1)
        xd = np.empty((m, 4))
        flat_grid(self.model.theta, self._grid[rows], tau_u, xd, self._u)

    def reset(self, reading: SensorReading) -> None:
        """Start at a reading (plant at rest): estimator, observer, and u_{k,M} from the flatness inverse."""
        self.estimator.reset(reading.z)
        phi = self.estimator.phi
        self.observer.reset(phi, 0.0, reading.p_left, reading.p_right)
        self._restart_sequence(self._index(reading.t), self.observer.tau_hat)
        self._stats = _Stats()
        self.last = None
        self._acc = 0.0
        self._is_reset = True

    def _nmpc_step(self, x0: np.ndarray, tau_hat: float, k: int) -> tuple[float, float]:
        """The NMPC part of a sample: from the estimated state x0 and tau_U_hat at sample k to the input.

        Fills ``self._info`` (the ``INFO_*`` statistics) and returns (u_left, u_right), Pa m^3/s. A subclass
        may replace it to close the same estimator, observer and valve inverse around another NMPC.
        """
        cfg = self.config
        th = self.model.theta
        nmpc_track_step(
            th,
            cfg.sample_time,
            x0,
            tau_hat,
            self._u,
            self._grid,
            k,
            self._weights,
            self._u_scale,
            cfg.iterations,
            cfg.max_halvings,
            cfg.armijo_sigma,
            cfg.cond_max,
            cfg.project_inputs,
            self._jac_mode,
            self._work,
            self._info,
            self._u_applied,
        )
        return float(self._u_applied[0]), float(self._u_applied[1])

    def step(self, reading: SensorReading) -> tuple[float, float]:
        """One sample: returns the valve voltages (v_left, v_right), 0..10 V."""
        t_start = time.perf_counter()
        if not self._is_reset:
            raise RuntimeError("Controller.step called before Controller.reset(reading)")
        if not all(math.isfinite(v) for v in (reading.z, reading.p_left, reading.p_right)):
            raise ValueError(f"t = {reading.t:.4f} s: non-finite sensor reading {reading!r}")
        cfg = self.config
        th = self.model.theta
        phi, w = self.estimator.update(reading.z, self._acc)
        tau_hat = self.observer.update(phi, w, reading.p_left, reading.p_right)
        x0 = self._x0
        x0[0], x0[1], x0[2], x0[3] = phi, w, reading.p_left, reading.p_right
        k = self._index(reading.t)
        t_nmpc = time.perf_counter()
        ul, ur = self._nmpc_step(x0, tau_hat, k)
        nmpc_time = time.perf_counter() - t_nmpc
        if not (math.isfinite(ul) and math.isfinite(ur)):
            # numerical breakdown of the step: restart the sequence from the flatness inverse, hold u_d now
            self._restart_sequence(k, tau_hat)
            ul, ur = float(self._u[0, 0]), float(self._u[0, 1])
            self._stats.restarts += 1
        vl = valve_voltage(th, ul, reading.p_left)
        vr = valve_voltage(th, ur, reading.p_right)
        if cfg.velocity_prediction:
            acc = model_acceleration(th, phi, w, reading.p_left, reading.p_right, tau_hat)
            self._acc = cfg.velocity_prediction * acc
        info = self._info
        fb = int(info[INFO_FALLBACK])
        s = self._stats
        s.steps += 1
        s.cholesky_fallbacks += fb
        s.line_search_failures += int(info[INFO_ETA] == 0.0)
        s.halvings += int(info[INFO_HALVINGS])
        s.active_inputs += int(info[INFO_ACTIVE])
        self.last = StepInfo(
            t=reading.t,
            k=k,
            phi=phi,
            phi_dot=w,
            tau_u_hat=tau_hat,
            u_left=ul,
            u_right=ur,
            v_left=vl,
            v_right=vr,
            cost_before=float(info[INFO_COST0]),
            cost_after=float(info[INFO_COST1]),
            eta=float(info[INFO_ETA]),
            halvings=int(info[INFO_HALVINGS]),
            fallbacks=fb,
            active=int(info[INFO_ACTIVE]),
            nmpc_time_s=nmpc_time,
            step_time_s=time.perf_counter() - t_start,
        )
        return vl, vr


__all__ = ["REF_COLUMNS", "Controller", "ControllerConfig", "StepInfo"]
