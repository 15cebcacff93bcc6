"""Build the MuJoCo model of the axis from a :class:`~pam_axis.twin.params.PlantParameters` set.

The MJCF file (``mjcf/linear_axis.xml``) carries the structure and the visual geometry; every physical
number is written here from the parameter set through :class:`mujoco.MjSpec`, by name:

- carriage: mass m_C (split between the carriage body and the head slider, which moves with it), body at the
  guide height l, viscous friction as joint damping (exactly viscous);
- rocker: mass m_R at s_R = l / 2, inertia about its COM J_R - m_R (l / 2)^2 (so that it is J_R about the
  pivot);
- connecting rods: point mass m_A welded to the rocker at l_A;
- head slider at l on the rocker (q = 0 there), so that the ``head_bearing`` connect is closed at qpos0;
- muscle mounts: frame (+-a, l_A), rocker (+-b, l_A) in the rocker frame;
- tension-only actuators: ``forcerange = (-F_max, 0)``; timestep and gravity.

The model is compiled with the process-global actuator callbacks suspended: MuJoCo's compiler evaluates the
actuators, and a callback of an unregistered model raises on purpose
(:mod:`pam_axis.twin.actuators.callbacks`).
"""

from __future__ import annotations

import math

import mujoco

from pam_axis.twin.actuators import callbacks
from pam_axis.twin.model.mjcf_files import mjcf_path
from pam_axis.twin.params import PlantParameters

#: Mass of the head bearing unit (the head slider body), kg. The chain holds it at (l tan(phi), l): it moves
#: exactly with the carriage, so it is counted IN m_C (the carriage body gets m_C minus this). A real mass
#: keeps the connect constraint's regularisation (MuJoCo scales it with the bodies' inverse masses) small:
#: phi_ddot within 0.14 % of eq. (1), where a 1 g slider made the chain 60 % soft (mjcf/README.md).
HEAD_SLIDER_MASS = 0.5
#: Rotational inertia of the point masses (head slider, connecting rods), kg m^2: negligible but > 0.
POINT_INERTIA = 1.0e-7
#: Height of the carriage's centre of mass above its head bearing point, m (no effect on a slide).
CARRIAGE_COM_HEIGHT = 0.04


def split_carriage_mass(carriage_mass: float) -> tuple[float, float]:
    """(carriage body, head slider body) masses, kg, that add up to m_C; the slider gets at most half."""
    slider = min(HEAD_SLIDER_MASS, 0.5 * carriage_mass)
    return carriage_mass - slider, slider


def rocker_inertia_about_com(params: PlantParameters) -> float:
    """I_C = J_R - m_R s_R^2 with s_R = l / 2, kg m^2 (parallel-axis theorem)."""
    mech = params.mechanics
    return mech.rocker_inertia - mech.rocker_mass * mech.rocker_com**2


def build_spec(params: PlantParameters, filename: str = "linear_axis.xml") -> mujoco.MjSpec:
    """Build the MJCF spec with every physical number taken from ``params``."""
    spec = mujoco.MjSpec.from_file(str(mjcf_path(filename)))
    mech, mus = params.mechanics, params.muscle
    lever, la, b = mech.lever_length, mech.mount_height, mech.rocker_mount_offset
    a = params.frame_mount_offset

    spec.option.timestep = params.simulation.timestep
    spec.option.gravity = [0.0, 0.0, -mech.gravity]
    # The chain constraint as stiff as MuJoCo allows (time constant 2 steps, critically damped).
    spec.equality("head_bearing").solref = [2.0 * params.simulation.timestep, 1.0]

    carriage = spec.body("carriage")
    carriage.pos = [0.0, 0.0, lever]
    carriage_body_mass, slider_mass = split_carriage_mass(mech.carriage_mass)
    carriage.mass = carriage_body_mass
    carriage.ipos = [0.0, 0.0, CARRIAGE_COM_HEIGHT]
    spec.joint("carriage_slide").damping = [params.friction.carriage_viscous, 0.0, 0.0]

    rocker = spec.body("rocker")
    rocker.mass = mech.rocker_mass
    rocker.ipos = [0.0, 0.0, mech.rocker_com]
    i_com = rocker_inertia_about_com(params)
    # About the hinge axis (y) and the other in-plane axis; the axial one (z) is a thin profile's.
    rocker.inertia = [i_com, i_com, max(0.01 * i_com, POINT_INERTIA)]

    rods = spec.body("connecting_rods")
    rods.pos = [0.0, 0.0, la]
    rods.mass = mech.rod_mass
    rods.inertia = [POINT_INERTIA] * 3

    slider = spec.body("head_slider")
    slider.pos = [0.0, 0.0, lever]
    slider.mass = slider_mass
    slider.inertia = [POINT_INERTIA] * 3

    spec.site("mount_frame_left").pos = [a, 0.0, la]
    spec.site("mount_frame_right").pos = [-a, 0.0, la]
    spec.site("mount_rocker_left").pos = [b, 0.0, la]
    spec.site("mount_rocker_right").pos = [-b, 0.0, la]

    for name in ("muscle_left", "muscle_right"):
        act = spec.actuator(name)
        act.forcerange = [-mus.max_force, 0.0]
        act.ctrlrange = [0.0, params.valve.max_voltage]

    _layout_visuals(spec, params)
    return spec


def _layout_visuals(spec: mujoco.MjSpec, params: PlantParameters) -> None:
    """Move the visual geometry with the geometry parameters (no physical effect)."""
    mech = params.mechanics
    lever, la, a = mech.lever_length, mech.mount_height, params.frame_mount_offset
    half_post = 0.5 * (la + 0.085)
    for name, sign in (("post_left", 1.0), ("post_right", -1.0)):
        geom = spec.geom(name)
        geom.pos = [sign * (a + 0.02), 0.0, la - half_post]
        geom.size = [0.02, 0.04, half_post]
    # The rocker reaches past the head bearing at the end stops, where it sits at sqrt(l^2 + z_stop^2).
    half_profile = 0.5 * (math.hypot(lever, mech.end_stop) + 0.05)
    profile = spec.geom("rocker_profile")
    profile.pos = [0.0, 0.0, half_profile]
    profile.size = [0.02, 0.02, half_profile]
    rail_z = lever + 0.04
    for name in ("guideway_front", "guideway_back"):
        body = spec.body(name)
        body.pos = [0.0, body.pos[1], rail_z]
    for name in ("column_left", "column_right"):
        geom = spec.geom(name)
        half = 0.5 * (rail_z + 0.07)
        geom.pos = [geom.pos[0], geom.pos[1], rail_z - half]
        geom.size = [0.02, 0.02, half]


def compile_spec(spec: mujoco.MjSpec) -> mujoco.MjModel:
    """Compile ``spec`` with the actuator callbacks suspended (restored afterwards)."""
    with callbacks.suspended():
        return spec.compile()


def build_model(params: PlantParameters, filename: str = "linear_axis.xml") -> mujoco.MjModel:
    """Build the compiled model of the plant described by ``params``."""
    return compile_spec(build_spec(params, filename))
