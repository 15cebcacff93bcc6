"""Rocker angle and rate from the quantised carriage encoder.

phi = atan(z / l) (eq. 1's z_C = l tan(phi) inverted). The rate is the backward difference of phi over one sample
followed by a first-order low-pass, w_k = w_{k-1} + alpha (dphi_k / t_s - w_{k-1}). A 10 um encoder step over
2 ms is 5 mm/s of raw rate; alpha = 0.3 (0.3 of the new sample at 2 ms, a time constant of t_s (1 - alpha) / alpha
= 4.7 ms) brings the quantisation noise down to about 1 mm/s at a lag small against the observer's and the NMPC's
time scales.
"""

from __future__ import annotations

from twin.kinematics import rocker_angle


class VelocityEstimator:
    """Backward difference of phi = atan(z / l) plus a first-order low-pass.

    Parameters
    ----------
    lever_length : l, m.
    sample_time : t_s, s.
    alpha : weight of the new raw sample, 0 < alpha <= 1 (1: no filtering).
    """

    def __init__(self, lever_length: float, sample_time: float, alpha: float = 0.3) -> None:
        if not 0.0 < alpha <= 1.0:
            raise ValueError(f"velocity filter alpha = {alpha!r} must lie in (0, 1]")
        if not sample_time > 0.0:
            raise ValueError(f"sample_time = {sample_time!r} s must be > 0")
        self.lever_length = float(lever_length)
        self.sample_time = float(sample_time)
        self.alpha = float(alpha)
        self.phi = 0.0
        self.phi_dot = 0.0

    def reset(self, z: float, phi_dot: float = 0.0) -> None:
        """Start at the encoder position z with the given rate (0: at rest)."""
        self.phi = rocker_angle(z, self.lever_length)
        self.phi_dot = float(phi_dot)

    def update(self, z: float) -> tuple[float, float]:
        """New encoder sample -> (phi, phi_dot estimate)."""
        phi = rocker_angle(z, self.lever_length)
        raw = (phi - self.phi) / self.sample_time
        self.phi_dot += self.alpha * (raw - self.phi_dot)
        self.phi = phi
        return phi, self.phi_dot
