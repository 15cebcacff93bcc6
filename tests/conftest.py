"""Shared fixtures: the plant with friction and hysteresis off, and the paper's eq. (1)-(2) written out."""

from __future__ import annotations

import dataclasses
import math
import os
from types import SimpleNamespace

import pytest

from pam_axis.twin.params import Friction, PlantParameters

# A command-line run the tests start that crashes in native code (a MuJoCo callback, numba, Rerun) prints the
# Python stack of every thread to its stderr, which the failing test shows.
os.environ.setdefault("PYTHONFAULTHANDLER", "1")


def _frictionless(params: PlantParameters | None = None) -> PlantParameters:
    """``params`` with carriage and pivot friction and the muscle hysteresis switched off."""
    params = params or PlantParameters()
    return dataclasses.replace(
        params,
        friction=Friction(carriage_coulomb=0.0, carriage_viscous=0.0, pivot_coulomb=0.0),
        muscle=dataclasses.replace(params.muscle, hysteresis=0.0),
    )


def _cross(u: tuple[float, ...], v: tuple[float, ...]) -> tuple[float, float, float]:
    return (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])


def _drive_torque(params: PlantParameters, phi: float, f_left: float, f_right: float) -> float:
    """Eq. (2) in the paper's xyz frame (y up, z along the guide): tau = e_x . sum_i F_Mi r_Fi x e_Mi.

    r_Fi is the rocker-side mount, (0, l_A cos(phi) -+ b sin(phi), l_A sin(phi) +- b cos(phi)); d_Mi points
    from it to the frame-side mount (0, l_A, +-a); e_Mi = d_Mi / |d_Mi|.
    """
    mech = params.mechanics
    la, b, a = mech.mount_height, mech.rocker_mount_offset, params.frame_mount_offset
    s, c = math.sin(phi), math.cos(phi)
    e_x = (1.0, 0.0, 0.0)
    tau = 0.0
    for sign, force in ((1.0, f_left), (-1.0, f_right)):
        r_f = (0.0, la * c - sign * b * s, la * s + sign * b * c)
        frame = (0.0, la, sign * a)
        d_m = tuple(fr - rf for fr, rf in zip(frame, r_f, strict=True))
        length = math.sqrt(sum(x * x for x in d_m))
        e_m = tuple(x / length for x in d_m)
        moment = _cross(r_f, tuple(force * e for e in e_m))
        tau += sum(ex * mx for ex, mx in zip(e_x, moment, strict=True))
    return tau


def _inertia(params: PlantParameters, phi: float) -> float:
    """J(phi) = m_C l^2 (1 + tan^2 phi)^2 + J_R + m_A l_A^2 (eq. 1)."""
    m = params.mechanics
    sec2 = 1.0 + math.tan(phi) ** 2
    return m.carriage_mass * m.lever_length**2 * sec2**2 + m.rocker_inertia + m.rod_mass * m.mount_height**2


def _k_term(params: PlantParameters, phi: float, phi_dot: float) -> float:
    """k(phi, phi_dot) = 2 m_C l^2 (1 + tan^2 phi)^2 tan(phi) phi_dot^2 - (m_R / 2 l + m_A l_A) g sin(phi)."""
    m = params.mechanics
    t = math.tan(phi)
    sec2 = 1.0 + t * t
    centrifugal = 2.0 * m.carriage_mass * m.lever_length**2 * sec2**2 * t * phi_dot**2
    gravity = (0.5 * m.rocker_mass * m.lever_length + m.rod_mass * m.mount_height) * m.gravity * math.sin(phi)
    return centrifugal - gravity


@pytest.fixture
def paper() -> SimpleNamespace:
    """Give the paper's mechanical model, eq. (1)-(2), written out independently of the twin."""
    return SimpleNamespace(
        drive_torque=_drive_torque, inertia=_inertia, k_term=_k_term, frictionless=_frictionless
    )


@pytest.fixture
def frictionless_params() -> PlantParameters:
    """Return the nominal plant with friction and hysteresis off."""
    return _frictionless()
