"""The native glue's struct offsets: computed from mujoco.introspect, checked at start-up, no private API.

:mod:`pam_axis.twin.actuators.layout` lays ``mjModel`` / ``mjData`` out as ctypes structures built from
MuJoCo's
own description of them and checks the result against a probe model's structs; a model's block is tied to
the model by the public address of its ``actuator_dynprm`` array.
"""

from __future__ import annotations

import ast
import copy
import ctypes
from pathlib import Path

import mujoco
import numpy as np
import pytest

from pam_axis.errors import RunError
from pam_axis.twin.actuators import block, callbacks, layout
from pam_axis.twin.actuators.layout import LayoutError
from pam_axis.twin.plant import Twin

REPO = Path(__file__).resolve().parents[2]


def test_offsets_read_the_twins_own_arrays() -> None:
    """Through the offsets, a twin model's nu and the pointers of its arrays are what the bindings say."""
    twin = Twin()
    m, d = twin.model, twin.data
    m_ptr, d_ptr = layout.struct_addresses(m, d)
    off = layout.offsets()
    assert ctypes.c_int64.from_address(m_ptr + off["model.nu"]).value == m.nu == 2
    assert ctypes.c_void_p.from_address(m_ptr + off["model.actuator_dynprm"]).value == block.dynprm_address(m)
    for name in layout.DATA_FIELDS:
        want = getattr(d, name).ctypes.data
        assert ctypes.c_void_p.from_address(d_ptr + off[f"data.{name}"]).value == want, name


def test_nested_fields_are_laid_out_too() -> None:
    """opt.timestep sits inside mjOption inside mjModel: read through, it is the model's control period."""
    twin = Twin()
    m_ptr, _ = layout.struct_addresses(twin.model, twin.data)
    timestep = ctypes.c_double.from_address(m_ptr + layout.field_offset("mjModel", "opt.timestep")).value
    assert timestep == twin.model.opt.timestep == twin.params.simulation.timestep


def test_a_wrong_offset_fails_the_start_up_check_in_one_line() -> None:
    good = layout.offsets()
    layout.check_layout(good)  # the real offsets pass
    bad = dict(good, **{"data.qvel": good["data.qvel"] + 8})
    with pytest.raises(LayoutError) as info:
        layout.check_layout(bad)
    text = str(info.value)
    assert "\n" not in text and isinstance(info.value, RunError)
    assert text.startswith(f"mujoco {mujoco.__version__}: its structs differ from the layout computed")
    assert "mjData.qvel reads " in text and "mjData.act reads" not in text


def test_a_release_whose_structs_differ_from_the_description_fails(monkeypatch) -> None:
    """A description that puts a field elsewhere than the struct has it: LayoutError from offsets()."""
    real = layout.field_offset

    def shifted(struct: str, path: str) -> int:
        return real(struct, path) - (8 if (struct, path) == ("mjModel", "nu") else 0)  # onto nv

    monkeypatch.setattr(layout, "field_offset", shifted)
    with pytest.raises(LayoutError, match=r"mjModel\.nu reads 6, the bindings say 3"):
        layout.offsets.__wrapped__()


def test_a_type_the_layout_does_not_know_fails(monkeypatch) -> None:
    monkeypatch.delitem(layout._SCALARS, "float")
    layout.struct_type.cache_clear()
    try:
        unknown = r"^mujoco [^:]+: mj\w+(\.\w+)+ has a type the layout does not know \(float\)"
        with pytest.raises(LayoutError, match=unknown):
            layout.struct_type("mjModel")
    finally:
        layout.struct_type.cache_clear()


def test_struct_addresses_restores_the_control_callback() -> None:
    twin = Twin()
    mine = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)(lambda m, d: None)
    previous = mujoco.get_mjcb_control()
    mujoco.set_mjcb_control(mine)
    try:
        layout.struct_addresses(twin.model, twin.data)
        assert (
            ctypes.cast(mujoco.get_mjcb_control(), ctypes.c_void_p).value
            == ctypes.cast(mine, ctypes.c_void_p).value
        )
    finally:
        mujoco.set_mjcb_control(previous)


def test_a_copy_of_a_twin_model_gets_no_native_physics() -> None:
    """The block names its model by the address of its dynprm array: a copy (same dynprm values) gets NaN."""
    twin = Twin()
    twin.reset(0.0, 3e5, 3e5)
    other = copy.copy(twin.model)
    data = mujoco.MjData(other)
    data.qpos[:] = twin.data.qpos
    data.act[:] = twin.data.act
    np.testing.assert_array_equal(other.actuator_dynprm, twin.model.actuator_dynprm)
    with callbacks.installed("native"):
        mujoco.mj_forward(twin.model, twin.data)
        mujoco.mj_forward(other, data)
    assert np.isfinite(twin.data.actuator_force).all()
    assert np.isnan(data.actuator_force).all()
    with pytest.raises(ValueError, match="packed for another model"):
        block.attach(other, twin.physics.block)


def test_the_native_glue_uses_no_private_mujoco_attribute() -> None:
    """No ``._address`` (or other underscore attribute of a MuJoCo object) in the twin's model package."""
    found = []
    for path in sorted((REPO / "twin" / "model").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Attribute) and node.attr in ("_address", "_from_model_ptr", "_sizes"):
                found.append(f"{path.name}:{node.lineno}: {ast.unparse(node)}")
    assert not found, found
