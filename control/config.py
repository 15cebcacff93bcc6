"""The controller's settings: one frozen dataclass, light to import (no compiled kernels)."""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["ControllerConfig"]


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
        observer's tau_U) used to predict the rate inside the low-pass (:mod:`pam_axis.control.estimator`); 0: plain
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
