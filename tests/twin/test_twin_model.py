"""The MJCF model: structure, names, parameters reaching the model, clean compile and step, callbacks."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from pam_axis.twin.actuators import callbacks
from pam_axis.twin.model.builder import HEAD_SLIDER_MASS, build_model
from pam_axis.twin.model.mjcf_files import mjcf_path
from pam_axis.twin.params import Mechanics, PlantParameters
from pam_axis.twin.plant import Twin

SCENES = ("linear_axis.xml", "scene.xml")
BODIES = ("base", "guideway_front", "guideway_back", "carriage", "rocker", "head_slider", "connecting_rods")
JOINTS = ("rocker_hinge", "head_slide", "carriage_slide")
SITES = ("mount_frame_left", "mount_frame_right", "mount_rocker_left", "mount_rocker_right", "head_bearing")


def _no_warnings(data: mujoco.MjData) -> None:
    counts = {mujoco.mjtWarning(i).name: int(data.warning[i].number) for i in range(len(data.warning))}
    assert not any(counts.values()), counts


def test_structure_pinned() -> None:
    model = build_model(PlantParameters())
    # act per muscle: spool position, spool velocity, Dahl hysteresis state, pressure
    assert (model.nq, model.nv, model.nu, model.na, model.ntendon, model.neq) == (3, 3, 2, 8, 2, 1)
    for name in BODIES:
        model.body(name)
    for name in JOINTS:
        model.joint(name)
    for name in SITES:
        model.site(name)
    for name in ("muscle_left", "muscle_right"):
        assert model.actuator(name).trntype[0] == mujoco.mjtTrn.mjTRN_TENDON
        assert model.actuator(name).trnid[0] == model.tendon(name).id
        assert model.actuator(name).dyntype[0] == mujoco.mjtDyn.mjDYN_USER
        assert model.actuator(name).gaintype[0] == mujoco.mjtGain.mjGAIN_USER
        assert model.actuator(name).biastype[0] == mujoco.mjtBias.mjBIAS_USER
        assert list(model.actuator(name).forcerange) == [-1500.0, 0.0]
    eq = model.equality("head_bearing")
    assert eq.type[0] == mujoco.mjtEq.mjEQ_CONNECT
    assert model.body(int(eq.obj1id[0])).name == "head_slider"
    assert model.body(int(eq.obj2id[0])).name == "carriage"
    assert model.joint("rocker_hinge").type[0] == mujoco.mjtJoint.mjJNT_HINGE
    assert list(model.joint("rocker_hinge").axis) == [0.0, 1.0, 0.0]
    assert list(model.joint("carriage_slide").axis) == [1.0, 0.0, 0.0]
    assert model.opt.timestep == PlantParameters().simulation.timestep
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER


@pytest.mark.parametrize("filename", SCENES)
def test_plain_file_loads_and_steps(filename: str) -> None:
    """The files load with plain from_xml_path (as MuJoCo's viewer does) and step from the home key."""
    with callbacks.suspended():
        model = mujoco.MjModel.from_xml_path(str(mjcf_path(filename)))
        data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
        for _ in range(200):
            mujoco.mj_step(model, data)
    _no_warnings(data)
    assert np.isfinite(data.qpos).all()


@pytest.mark.parametrize("filename", SCENES)
def test_twin_scene_steps_without_warnings(filename: str) -> None:
    """Every scene, built into a twin, steps 0.4 s under deterministic valve commands, no MuJoCo warning."""
    twin = Twin(PlantParameters(), filename=filename)
    with twin:
        twin.reset(0.0, 4e5, 4e5)
        for k in range(200):
            twin.step((5.0 + 1.5 * np.sin(k * 0.05), 5.0 - 1.5 * np.sin(k * 0.05)))
        _no_warnings(twin.data)
        assert abs(twin.state().z) > 1e-3


def test_parameters_reach_the_model() -> None:
    mech = Mechanics(
        carriage_mass=25.0,
        lever_length=0.8,
        rocker_mass=4.0,
        rocker_inertia=1.0,
        rod_mass=1.5,
        mount_height=0.15,
        rocker_mount_offset=0.05,
    )
    params = dataclasses.replace(PlantParameters(), mechanics=mech)
    m = build_model(params)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    assert m.body("carriage").mass[0] + m.body("head_slider").mass[0] == pytest.approx(25.0)
    assert m.body("head_slider").mass[0] == HEAD_SLIDER_MASS
    assert m.body("rocker").mass[0] == 4.0
    assert m.body("rocker").ipos[2] == pytest.approx(0.4)
    # inertia about the pivot is J_R
    assert m.body("rocker").inertia[1] + 4.0 * 0.4**2 == pytest.approx(1.0)
    assert m.body("connecting_rods").mass[0] == 1.5
    assert d.body("connecting_rods").xpos[2] == pytest.approx(0.15)
    assert d.body("carriage").xpos[2] == pytest.approx(0.8)
    a = params.frame_mount_offset
    assert list(d.site("mount_frame_left").xpos) == pytest.approx([a, 0.0, 0.15])
    assert list(d.site("mount_frame_right").xpos) == pytest.approx([-a, 0.0, 0.15])
    assert list(d.site("mount_rocker_left").xpos) == pytest.approx([0.05, 0.0, 0.15])
    assert list(d.site("mount_rocker_right").xpos) == pytest.approx([-0.05, 0.0, 0.15])
    assert list(d.site("head_bearing").xpos) == pytest.approx([0.0, 0.0, 0.8])
    assert m.joint("carriage_slide").damping[0] == params.friction.carriage_viscous


def test_context_manager_restores_previous_callbacks() -> None:
    def mine(m: mujoco.MjModel, d: mujoco.MjData, i: int) -> float:
        return 0.0

    previous = callbacks.current()
    mujoco.set_mjcb_act_dyn(mine)
    try:
        twin = Twin()
        with twin:
            assert callbacks.is_installed()
            with twin:  # nested: restores the outer installation
                assert callbacks.is_installed()
            assert callbacks.is_installed()
        assert mujoco.get_mjcb_act_dyn() is mine
        assert mujoco.get_mjcb_act_gain() is previous[1]
        with pytest.raises(RuntimeError):  # restored also when the body raises
            with twin:
                raise RuntimeError("boom")
        assert mujoco.get_mjcb_act_dyn() is mine
    finally:
        callbacks.uninstall(previous)


def test_install_uninstall_for_workers() -> None:
    previous = callbacks.install()
    try:
        assert callbacks.is_installed()
        twin = Twin()  # compiling works while installed (the builder suspends them)
        twin.step((6.0, 4.0))
        assert twin.state().p_left > 4e5
    finally:
        callbacks.uninstall(previous)
    assert callbacks.current() == previous


def test_unregistered_model_raises_instead_of_silent_zero() -> None:
    with callbacks.suspended():
        model = mujoco.MjModel.from_xml_path(str(mjcf_path("linear_axis.xml")))
    data = mujoco.MjData(model)
    with (
        callbacks.installed("python"),
        pytest.raises(callbacks.UnregisteredModelError, match="no twin physics"),
    ):
        mujoco.mj_step(model, data)
    # the compiled callbacks cannot raise: the model gets NaN forces (a twin then reports a non-finite state)
    with callbacks.installed("native"):
        mujoco.mj_step(model, data)
    assert np.isnan(data.actuator_force).all()
    assert not np.isfinite(data.qpos).all()


def test_two_twins_dispatch_on_their_own_model() -> None:
    """Two twins with different plants in one process each get their own physics."""
    light = Twin(PlantParameters())
    heavy = Twin(PlantParameters().with_carriage_mass(43.0))
    with light:
        for _ in range(100):
            light.step((8.0, 2.0))
            heavy.step((8.0, 2.0))
    assert heavy.state().z < 0.8 * light.state().z
