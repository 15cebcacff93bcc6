"""What leaves the twin: the sensor readings the controller sees and the true state kept for logging."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class SensorReading:
    """One sample of the rig's sensors, as the controller sees it (SI).

    Attributes
    ----------
    t : float
        Sample time, s.
    z : float
        Carriage position from the incremental encoder (quantised), m.
    p_left, p_right : float
        Measured absolute muscle pressures (noisy), Pa.
    """

    t: float
    z: float
    p_left: float
    p_right: float


@dataclass(frozen=True, slots=True)
class TrueState:
    """The twin's true state at one instant (SI). For logging and tests only, never for the controller.

    Attributes
    ----------
    t : float
        Sim time, s.
    phi, phi_dot : float
        Rocker angle from the plumb line, rad, and its rate, rad/s.
    z, z_dot : float
        Carriage position, m, and velocity, m/s (from the carriage joint).
    p_left, p_right : float
        Absolute muscle pressures, Pa.
    force_left, force_right : float
        muscle tensions, N (>= 0).
    contraction_left, contraction_right : float
        Contraction lengths dl = l_M - tendon length, m.
    spool_left, spool_right : float
        Spool positions as equivalent voltage, V.
    """

    t: float
    phi: float
    phi_dot: float
    z: float
    z_dot: float
    p_left: float
    p_right: float
    force_left: float
    force_right: float
    contraction_left: float
    contraction_right: float
    spool_left: float
    spool_right: float
