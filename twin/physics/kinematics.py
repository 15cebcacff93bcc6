"""Geometry of the rocker mechanism: carriage position and muscle lengths, eq. (3)-(4).

The functions use plain arithmetic and :mod:`math` only, so the same source serves the plant (interpreted,
on floats) and the controller (compiled with numba).

Frames: the paper's yz-plane with the pivot at the origin, y up (plumb line), z along the carriage guide.
``side = +1`` is the left muscle (upper sign of eq. 3; frame end at z = +a, it pulls towards +z),
``side = -1`` the right one.
"""

from __future__ import annotations

import math

from numba.extending import register_jitable

LEFT = 1.0
RIGHT = -1.0


@register_jitable
def carriage_position(phi: float, lever_length: float) -> float:
    """z_C = l tan(phi), m."""
    return lever_length * math.tan(phi)


@register_jitable
def rocker_angle(z: float, lever_length: float) -> float:
    """Rocker angle phi = atan(z_C / l), rad (inverse of :func:`carriage_position`)."""
    return math.atan(z / lever_length)


@register_jitable
def muscle_length(
    phi: float, mount_height: float, frame_offset: float, rocker_offset: float, side: float
) -> tuple[float, float, float]:
    """Muscle length d_Mi(phi) of eq. (3) and its first two derivatives with respect to phi.

    d_Miy = -l_A cos(phi) +- b sin(phi) + l_A,  d_Miz = -l_A sin(phi) -+ b cos(phi) +- a.

    Returns
    -------
    tuple[float, float, float]
        (d, dd/dphi, d2d/dphi2) in m, m/rad, m/rad^2.
    """
    s, c = math.sin(phi), math.cos(phi)
    la, a, b = mount_height, frame_offset, rocker_offset
    dy = -la * c + side * b * s + la
    dz = -la * s - side * b * c + side * a
    dy1 = la * s + side * b * c
    dz1 = -la * c + side * b * s
    dy2 = la * c - side * b * s
    dz2 = la * s + side * b * c
    d = math.sqrt(dy * dy + dz * dz)
    d1 = (dy * dy1 + dz * dz1) / d
    d2 = (dy1 * dy1 + dy * dy2 + dz1 * dz1 + dz * dz2 - d1 * d1) / d
    return d, d1, d2


@register_jitable
def contraction(
    phi: float, muscle_len: float, mount_height: float, frame_offset: float, rocker_offset: float, side: float
) -> tuple[float, float, float]:
    """Contraction length dl_Mi = l_M - d_Mi(phi), eq. (4), and its derivatives with respect to phi."""
    d, d1, d2 = muscle_length(phi, mount_height, frame_offset, rocker_offset, side)
    return muscle_len - d, -d1, -d2
