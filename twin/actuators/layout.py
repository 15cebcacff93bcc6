"""Where compiled code finds MuJoCo's arrays: byte offsets of fields in the ``mjModel`` / ``mjData`` structs.

A native callback gets raw ``mjModel*`` / ``mjData*`` pointers. The arrays it reads (``act``, ``qvel``,
``actuator_dynprm``, ...) are pointer fields of those structs; their offsets depend on the MuJoCo release.
They are computed here from MuJoCo's own description of its structs, :mod:`mujoco.introspect` (every field
of ``mjModel`` and ``mjData`` in declaration order, with its C type): a :mod:`ctypes` structure is built
from that description (nested structs, anonymous structs and fixed-size arrays included), and ctypes lays it
out by the platform's C rules, so a field's offset is its ``ctypes`` field offset.

:func:`offsets` checks the computed layout once, at start-up, against the structs of a probe model (fields
read through the computed offsets must equal what the Python bindings report: the sizes ``nq``, ``nv``,
``nu``, ..., ``opt.timestep``, ``time`` and the addresses of the arrays). A release whose structs differ from
its description fails there with one :class:`LayoutError` line instead of running compiled code on the
wrong bytes. The raw struct addresses of the probe come from MuJoCo itself: a ctypes callback installed for
one :func:`mujoco.mj_forward` (``mjcb_control``) receives them (:func:`struct_addresses`).
"""

from __future__ import annotations

import ctypes
import functools
from typing import Any

import mujoco
from mujoco.introspect import ast_nodes
from mujoco.introspect.structs import STRUCTS

from pam_axis.errors import RunError

#: mjData pointer fields the native callbacks read or write.
DATA_FIELDS = ("act", "act_dot", "actuator_length", "actuator_velocity", "ctrl", "qvel", "qfrc_passive")
#: mjModel pointer fields the native callbacks read.
MODEL_FIELDS = ("actuator_dynprm",)
#: mjModel integer fields the native callbacks read (``mjtSize``, 8 bytes).
MODEL_SIZES = ("nu",)

#: C scalar types of MuJoCo's structs -> their ctypes type (``mjtSize`` is ``int64_t``, ``mjtBool`` and
#: ``mjtByte`` are ``unsigned char``, ``mjtNum`` is ``double``).
_SCALARS: dict[str, Any] = {
    "mjtNum": ctypes.c_double,
    "double": ctypes.c_double,
    "float": ctypes.c_float,
    "mjtSize": ctypes.c_int64,
    "int": ctypes.c_int,
    "unsigned int": ctypes.c_uint,
    "mjtBool": ctypes.c_ubyte,
    "mjtByte": ctypes.c_ubyte,
    "unsigned char": ctypes.c_ubyte,
    "char": ctypes.c_char,
    "size_t": ctypes.c_size_t,
    "uintptr_t": ctypes.c_size_t,
    "uint64_t": ctypes.c_uint64,
    "int64_t": ctypes.c_int64,
}
#: Sizes compared between the bindings and the struct read through the computed offsets (``mjtSize``).
_CHECKED_MODEL_SIZES = ("nq", "nv", "nu", "na", "nbody", "njnt", "ngeom", "ntendon")
#: A control period no model has by accident, set on the probe model and read back through its offset.
_PROBE_TIMESTEP = 0.0013671875
#: A simulation time no data has by accident, set on the probe data and read back through its offset.
_PROBE_TIME = 12.375


class LayoutError(RunError):
    """MuJoCo's structs differ from the layout computed from their description (:mod:`mujoco.introspect`)."""


def _ctype(decl: object, where: str) -> Any:
    """Return the ctypes type of one field declaration of :mod:`mujoco.introspect`."""
    if isinstance(decl, ast_nodes.PointerType):
        return ctypes.c_void_p
    if isinstance(decl, ast_nodes.ArrayType):
        ctype = _ctype(decl.inner_type, where)
        for extent in reversed(tuple(decl.extents)):
            if not isinstance(extent, int):  # a symbolic extent: the description leaves the size open
                raise LayoutError(f"mujoco {mujoco.__version__}: {where} has an array extent {extent!r}")
            ctype = ctype * extent
        return ctype
    if isinstance(decl, ast_nodes.AnonymousStructDecl):
        return _structure(where, tuple(decl.fields))
    if isinstance(decl, ast_nodes.ValueType):
        if decl.name in _SCALARS:
            return _SCALARS[decl.name]
        if decl.name in STRUCTS:
            return struct_type(decl.name)
    raise LayoutError(
        f"mujoco {mujoco.__version__}: {where} has a type the layout does not know ({decl}); "
        "the native callbacks cannot be used with this release"
    )


def _structure(name: str, fields: tuple[Any, ...]) -> type[ctypes.Structure]:
    members = [(f.name, _ctype(f.type, f"{name}.{f.name}")) for f in fields]
    return type(name, (ctypes.Structure,), {"_fields_": members})


@functools.cache
def struct_type(name: str) -> type[ctypes.Structure]:
    """Return a :class:`ctypes.Structure` laid out like MuJoCo's struct ``name`` (``"mjModel"``, ...).

    Built from :data:`mujoco.introspect.structs.STRUCTS`; an unknown field type raises :class:`LayoutError`.
    """
    return _structure(name, tuple(STRUCTS[name].fields))


def field_offset(struct: str, path: str) -> int:
    """Return the byte offset of field ``path`` (dotted for nested structs, e.g. ``"opt.timestep"``)."""
    ctype: Any = struct_type(struct)
    offset = 0
    for part in path.split("."):
        offset += getattr(ctype, part).offset
        ctype = dict(ctype._fields_)[part]
    return offset


def struct_addresses(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[int, int]:
    """Return the raw ``mjModel*`` and ``mjData*`` addresses of ``model`` and ``data``.

    MuJoCo hands them to a ctypes callback installed as ``mjcb_control`` for one :func:`mujoco.mj_forward`
    of ``data`` (which updates ``data``; the previous control callback is restored afterwards). Meant for a
    model nothing else steps at the same time (the callback is global): the probe model of the start-up
    check, a test's model.
    """
    seen: list[tuple[int, int]] = []
    callback = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)(lambda m, d: seen.append((m, d)))
    previous = mujoco.get_mjcb_control()
    mujoco.set_mjcb_control(callback)
    try:
        mujoco.mj_forward(model, data)
    finally:
        mujoco.set_mjcb_control(previous)
    if not seen:
        raise LayoutError(f"mujoco {mujoco.__version__}: mj_forward did not call mjcb_control")
    return int(seen[0][0] or 0), int(seen[0][1] or 0)


def _probe_model() -> mujoco.MjModel:
    """Return a small model whose sizes differ: nq 7, nv 6, nu 3, na 2, nbody 5, njnt 4, ntendon 1."""
    slides = "".join(
        f'<body><joint name="j{i}" type="slide"/><geom size="0.1" mass="1"/></body>' for i in range(3)
    )
    ball = '<body><joint type="ball"/><geom size="0.1" mass="1"/></body>'
    motors = '<general joint="j0" dyntype="integrator"/><general joint="j1" dyntype="integrator"/>'
    motors += '<general joint="j2"/>'
    tendon = '<tendon><fixed name="t"><joint joint="j0" coef="1"/></fixed></tendon>'
    xml = f"<mujoco><worldbody>{slides}{ball}</worldbody>{tendon}<actuator>{motors}</actuator></mujoco>"
    return mujoco.MjModel.from_xml_string(xml)


def check_layout(out: dict[str, int]) -> None:
    """Check offsets against MuJoCo's structs of a probe model; :class:`LayoutError` if any differs.

    Parameters
    ----------
    out : dict[str, int]
        Offsets as :func:`offsets` gives them (``"model.nu"``, ``"data.act"``, ...). Each is read through:
        an integer field must equal the bindings' value, a pointer field the address of the bindings'
        array. So are, through :func:`field_offset`, the probe's sizes (``_CHECKED_MODEL_SIZES``),
        ``opt.timestep``, ``time`` and the addresses of ``qpos``, ``body_mass`` and ``actuator_gainprm``.
    """
    model = _probe_model()
    model.opt.timestep = _PROBE_TIMESTEP
    data = mujoco.MjData(model)
    data.time = _PROBE_TIME
    m_ptr, d_ptr = struct_addresses(model, data)
    if not (m_ptr and d_ptr):
        raise LayoutError(f"mujoco {mujoco.__version__}: mjcb_control got a null model or data")
    bases = {"mjModel": (m_ptr, model), "mjData": (d_ptr, data)}

    def expect(struct: str, name: str, offset: int) -> tuple[str, Any, Any]:
        """(field, read at ``offset``, what the bindings report)."""
        base, obj = bases[struct]
        value = getattr(obj, name) if "." not in name else getattr(obj.opt, name.split(".")[1])
        if isinstance(value, int):
            return f"{struct}.{name}", ctypes.c_int64.from_address(base + offset).value, value
        if isinstance(value, float):
            return f"{struct}.{name}", ctypes.c_double.from_address(base + offset).value, value
        return f"{struct}.{name}", ctypes.c_void_p.from_address(base + offset).value, int(value.ctypes.data)

    checks = []
    for key, offset in out.items():
        kind, name = key.split(".", 1)
        checks.append(expect("mjModel" if kind == "model" else "mjData", name, offset))
    extra = {
        "mjModel": (*_CHECKED_MODEL_SIZES, "opt.timestep", "body_mass", "actuator_gainprm"),
        "mjData": ("time", "qpos"),
    }
    for struct, names in extra.items():
        checks.extend(expect(struct, name, field_offset(struct, name)) for name in names)
    wrong = [f"{what} reads {got!r}, the bindings say {want!r}" for what, got, want in checks if got != want]
    if wrong:
        raise LayoutError(
            f"mujoco {mujoco.__version__}: its structs differ from the layout computed from "
            f"mujoco.introspect ({'; '.join(wrong)}); the native callbacks cannot be used with this release"
        )


@functools.cache
def offsets() -> dict[str, int]:
    """Byte offsets ``{"data.act": ..., "model.actuator_dynprm": ..., "model.nu": ...}`` in this release.

    Computed from :mod:`mujoco.introspect` and checked once against a probe model (:func:`check_layout`).

    Raises
    ------
    LayoutError
        If MuJoCo's structs differ from the computed layout (or use a type it does not know).
    """
    out = {f"data.{name}": field_offset("mjData", name) for name in DATA_FIELDS}
    out.update({f"model.{name}": field_offset("mjModel", name) for name in MODEL_FIELDS})
    out.update({f"model.{name}": field_offset("mjModel", name) for name in MODEL_SIZES})
    check_layout(out)
    return out


def fingerprint() -> str:
    """Return a string that changes with the offsets and MuJoCo version (part of the compiled cache's key)."""
    items = ",".join(f"{k}={v}" for k, v in sorted(offsets().items()))
    return f"mujoco {mujoco.__version__}; mjNDYN {mujoco.mjNDYN}; {items}"
