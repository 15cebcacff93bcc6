"""The twin's closed chain reproduces the paper's kinematics and mechanics, eq. (1)-(4)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import mujoco
import numpy as np
import pytest

from pam_axis.twin.params import PlantParameters
from pam_axis.twin.physics import kinematics
from pam_axis.twin.plant import Twin

PHIS = np.linspace(-0.48, 0.48, 13)  # beyond the end stops (+-0.40 m is +-0.49 rad)


def set_motion(twin: Twin, phi: float, phi_dot: float, p_left: float, p_right: float) -> None:
    """Put the twin at (phi, phi_dot) with all three joints consistent, then mj_forward."""
    lever = twin.params.mechanics.lever_length
    twin.reset(lever * math.tan(phi), p_left, p_right)
    d, m = twin.data, twin.model
    sec = 1.0 / math.cos(phi)
    d.qvel[m.joint("rocker_hinge").dofadr[0]] = phi_dot
    d.qvel[m.joint("head_slide").dofadr[0]] = lever * sec * math.tan(phi) * phi_dot  # d/dt (l / cos phi)
    d.qvel[m.joint("carriage_slide").dofadr[0]] = lever * sec * sec * phi_dot  # d/dt (l tan phi)
    mujoco.mj_forward(m, d)


def test_tendon_length_is_eq3() -> None:
    """Tendon length = d_Mi(phi) of eq. (3) within 1e-6 m over the rocker range, both muscles."""
    params = PlantParameters()
    mech = params.mechanics
    twin = Twin(params)
    for phi in PHIS:
        twin.reset(mech.lever_length * math.tan(phi), 4e5, 4e5)
        for name, side in (("muscle_left", kinematics.LEFT), ("muscle_right", kinematics.RIGHT)):
            d_eq3 = kinematics.muscle_length(
                phi, mech.mount_height, params.frame_mount_offset, mech.rocker_mount_offset, side
            )[0]
            assert abs(twin.data.tendon(name).length[0] - d_eq3) < 1e-6


def test_contraction_range_matches_parameter_sheet() -> None:
    """Contraction 2.3 % .. 16.3 % over +-0.33 m (docs/parameters.md, section 10)."""
    twin = Twin()
    kappas = []
    for z in (-0.33, 0.33):
        twin.reset(z, 4e5, 4e5)
        s = twin.state()
        kappas += [s.contraction_left / 0.8, s.contraction_right / 0.8]
    assert min(kappas) == pytest.approx(0.023, abs=1e-3)
    assert max(kappas) == pytest.approx(0.163, abs=1e-3)


def test_tendon_torque_is_eq2(paper: SimpleNamespace) -> None:
    """The generalised torque of the two tendons on the rocker hinge equals eq. (2) for the same forces."""
    params = PlantParameters()
    twin = Twin(params)
    m = twin.model
    hinge = m.joint("rocker_hinge").dofadr[0]
    with twin:
        for phi in PHIS:
            for p_l, p_r in ((4e5, 4e5), (6e5, 2.5e5), (2.5e5, 6.5e5)):
                twin.reset(params.mechanics.lever_length * math.tan(phi), p_l, p_r)
                d = twin.data
                f_l = -d.actuator("muscle_left").force[0]
                f_r = -d.actuator("muscle_right").force[0]
                assert f_l >= 0.0 and f_r >= 0.0
                tau = paper.drive_torque(params, phi, f_l, f_r)
                assert abs(d.qfrc_actuator[hinge] - tau) < 1e-9 * max(1.0, abs(tau))
                # the tendons act on the rocker only (exact: the tendon Jacobian has no other dof)
                others = [j for j in range(m.nv) if j != hinge]
                assert np.abs(d.qfrc_actuator[others]).max() == 0.0


def test_actuator_sign_pulls() -> None:
    """MuJoCo's tendon actuator force is negative when pulling; the left muscle turns the rocker to +phi."""
    twin = Twin(PlantParameters())
    hinge = twin.model.joint("rocker_hinge").dofadr[0]
    with twin:
        twin.reset(0.0, 6e5, 3e5)
        d = twin.data
        assert d.actuator("muscle_left").force[0] < 0.0
        assert d.actuator("muscle_right").force[0] < 0.0
        assert d.qfrc_actuator[hinge] > 0.0
        assert d.qacc[hinge] > 0.0
        f_l, _ = twin.muscle_forces()
        assert f_l == pytest.approx(-d.actuator("muscle_left").force[0], rel=1e-12)


def test_tension_only_clipping() -> None:
    """At low pressure and high contraction the tendon goes slack, never pushes.

    The force polynomial of eq. (7) goes negative there.
    """
    twin = Twin(PlantParameters())
    with twin:
        twin.reset(0.33, 1.0e5, 4e5)  # left muscle contracted 16 % at 1 bar: eq. (7) is negative there
        s = twin.state()
        assert s.force_left == 0.0  # exact: a slack tendon's force is set to zero
        assert twin.data.actuator("muscle_left").force[0] == 0.0


@pytest.mark.parametrize("phi", [-0.42, -0.2, 0.0, 0.15, 0.42])
@pytest.mark.parametrize("phi_dot", [0.0, -1.5, 2.0])
def test_rocker_acceleration_is_eq1(
    paper: SimpleNamespace, frictionless_params: PlantParameters, phi: float, phi_dot: float
) -> None:
    """The closed chain's phi_ddot = (tau - k(phi, phi_dot)) / J(phi) of eq. (1) within 1 %.

    Friction and hysteresis off. Measured: 0.14 % at most away from a near cancellation (the connect
    constraint's regularisation).
    """
    params = frictionless_params
    twin = Twin(params)
    hinge = twin.model.joint("rocker_hinge").dofadr[0]
    with twin:
        for p_l, p_r in ((6.5e5, 2.5e5), (2.5e5, 6.5e5)):
            set_motion(twin, phi, phi_dot, p_l, p_r)
            f_l, f_r = twin.muscle_forces()
            ref = (
                paper.drive_torque(params, phi, f_l, f_r) - paper.k_term(params, phi, phi_dot)
            ) / paper.inertia(params, phi)
            assert abs(ref) > 0.5  # a real acceleration (rad/s^2), so that 1 % means something
            assert twin.data.qacc[hinge] == pytest.approx(ref, rel=0.01)


def test_chain_error_small_at_task_accelerations(paper: SimpleNamespace) -> None:
    """Full valve authority (bang-bang, beyond the task's 3-4 m/s^2): carriage = l tan(phi) within 0.1 mm."""
    params = PlantParameters()
    twin = Twin(params)
    lever = params.mechanics.lever_length
    worst_chain = worst_kin = 0.0
    max_acc = 0.0
    with twin:
        twin.reset(-0.2, *twin.equilibrium_pressures(-0.2, 4e5))
        z_prev = v_prev = None
        for k in range(400):
            u = (9.0, 1.0) if k < 120 else (1.0, 9.0)
            twin.step(u)
            s = twin.state()
            worst_kin = max(worst_kin, abs(s.z - lever * math.tan(s.phi)))
            worst_chain = max(worst_chain, twin.chain_error())
            if v_prev is not None:
                max_acc = max(max_acc, abs(s.z_dot - v_prev) / 2e-3)
            z_prev, v_prev = s.z, s.z_dot
            if abs(s.z) > 0.3:
                break
    assert z_prev is not None
    assert max_acc > 4.0  # the run does reach the task's accelerations
    assert worst_kin < 1e-4
    assert worst_chain < 1e-4


def test_carriage_position_is_l_tan_phi_on_the_twins_chain() -> None:
    """z_C = l tan(phi) (the paper, sec. 2), where MuJoCo's forward kinematics puts the head and the carriage.

    The head slider rides on the rocker at l / cos(phi) from the pivot: its position along the guide is
    (l / cos(phi)) sin(phi) = l tan(phi), computed by MuJoCo from the hinge and slider joints alone.
    """
    params = PlantParameters()
    lever = params.mechanics.lever_length
    twin = Twin(params)
    m, d = twin.model, twin.data
    hinge = m.joint("rocker_hinge").qposadr[0]
    for phi in PHIS:
        twin.reset(lever * math.tan(phi), 4e5, 4e5)
        mujoco.mj_forward(m, d)
        angle = d.qpos[hinge]
        z = kinematics.carriage_position(angle, lever)
        assert z == pytest.approx(d.body("head_slider").xpos[0], abs=1e-12)
        assert z == pytest.approx(d.body("carriage").xpos[0], abs=1e-12)
        assert kinematics.rocker_angle(d.body("carriage").xpos[0], lever) == pytest.approx(angle, abs=1e-12)
    assert kinematics.carriage_position(math.pi / 6, 0.9) == pytest.approx(0.9 / math.sqrt(3.0), rel=1e-15)
