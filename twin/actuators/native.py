r"""The twin's MuJoCo callbacks compiled: numba ``cfunc``\\ s installed as native function pointers.

Same physics, same arithmetic as the readable Python reference (:mod:`pam_axis.twin.actuators.callbacks`),
calling
the same :mod:`pam_axis.twin.physics` formulas, compiled. Each callback gets raw ``mjModel*`` / ``mjData*``:

- it finds the arrays it reads through the struct offsets of :mod:`pam_axis.twin.actuators.layout` (computed
  from MuJoCo's struct description and checked at start-up; compile-time constants of this MuJoCo release,
  the compiled cache is keyed on them);
- it finds the model's parameters through the address in the ``dynprm`` of the model's muscle actuators
  (:mod:`pam_axis.twin.actuators.block`), and checks the block's tag and that the block was made for this very
  model (it holds the address of the model's ``actuator_dynprm`` array). A model without one (not built by
  the twin, or a copy) gets NaN from the actuator callbacks - MuJoCo then flags the step
  (``mjWARN_BADQACC``) - and no friction;
- it writes only into the ``mjData`` it is called with: any number of threads may step datas at once, without
  the GIL (``mujoco.rollout``).

:data:`CALLBACKS` holds the four ctypes function pointers (act_dyn, act_gain, act_bias, passive) that
:func:`pam_axis.twin.actuators.callbacks.install` sets; this module is imported (and the kernels compiled, or
loaded from the cache) on first use of the native physics.
"""

from __future__ import annotations

import ctypes
import math
from pathlib import Path

import numba
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

import pam_axis.packed
import pam_axis.twin.physics.friction
import pam_axis.twin.physics.muscle
import pam_axis.twin.physics.spool
import pam_axis.twin.physics.valve
from pam_axis import _kernel_cache
from pam_axis.twin.actuators import block, layout
from pam_axis.twin.physics.friction import coulomb, stribeck
from pam_axis.twin.physics.muscle import dahl_factor, dahl_step, hysteresis_factor, poly, pressure_rate
from pam_axis.twin.physics.spool import spool_step
from pam_axis.twin.physics.valve import path_conductances, path_mass_flow

_kernel_cache.declare(
    [Path(__file__), Path(block.__file__), Path(layout.__file__), Path(pam_axis.packed.__file__)]
    + [
        Path(mod.__file__)
        for mod in (
            pam_axis.twin.physics.friction,
            pam_axis.twin.physics.muscle,
            pam_axis.twin.physics.spool,
            pam_axis.twin.physics.valve,
        )
    ],
    extra=layout.fingerprint(),
)

# Struct offsets (bytes) and block indices: module constants, frozen into the compiled code.
_OFF = layout.offsets()
D_ACT = _OFF["data.act"]
D_ACT_DOT = _OFF["data.act_dot"]
D_LENGTH = _OFF["data.actuator_length"]
D_VELOCITY = _OFF["data.actuator_velocity"]
D_CTRL = _OFF["data.ctrl"]
D_QVEL = _OFF["data.qvel"]
D_QFRC_PASSIVE = _OFF["data.qfrc_passive"]
M_DYNPRM = _OFF["model.actuator_dynprm"]
M_NU = _OFF["model.nu"]
NDYN = 10
TAG = block.TAG
SIZE = block.SIZE
_O = block.OFFSET
B_DYNPRM = _O["dynprm_address"]
B_IS_MUSCLE = _O["is_muscle"]
B_ACT = _O["act_address"]
B_CART_DOF = _O["carriage_dof"]
B_HINGE_DOF = _O["hinge_dof"]
B_DT = _O["timestep"]
B_LM = _O["muscle_length"]
B_FA = _O["force_a"]
B_FB = _O["force_b"]
B_VA = _O["volume_a"]
B_VB0 = _O["volume_b0"]
B_VB1 = _O["volume_b1"]
B_N = _O["polytropic_exponent"]
B_H = _O["hysteresis"]
B_VH = _O["hysteresis_rate"]
B_HMODEL = _O["hysteresis_model"]
B_HLEN = _O["hysteresis_length"]
DAHL = block.HYSTERESIS_DAHL
B_RT = _O["rt"]
B_TEMP = _O["temperature"]
B_SUPPLY = _O["supply_pressure"]
B_EXHAUST = _O["exhaust_pressure"]
B_CMAX = _O["sonic_conductance"]
B_B = _O["critical_ratio"]
B_CVENT = _O["vent_sonic_conductance"]
B_BVENT = _O["vent_critical_ratio"]
B_RHO0 = _O["reference_density"]
B_TREF = _O["reference_temperature"]
B_CLOSED = _O["closed_voltage"]
B_VMAX = _O["max_voltage"]
B_OVERLAP = _O["overlap"]
B_LEAK = _O["leakage"]
B_FULL = _O["spool_full"]
B_HALF = _O["spool_half"]
B_STOP = _O["spool_stop_tolerance"]
B_CC = _O["carriage_coulomb"]
B_CS = _O["carriage_smoothing"]
B_CST = _O["carriage_stribeck"]
B_VST = _O["stribeck_velocity"]
B_PC = _O["pivot_coulomb"]
B_PS = _O["pivot_smoothing"]
S_X = block.ACT_SPOOL
S_V = block.ACT_SPOOL_RATE
S_Z = block.ACT_HYSTERESIS
A_DIM = block.ACT_DIM
S_P = block.ACT_PRESSURE


@intrinsic
def _address(typingctx, ptr):
    """Return the integer address of a raw pointer."""
    if not isinstance(ptr, types.RawPointer):
        return None

    def codegen(context, builder, signature, args):
        return builder.ptrtoint(args[0], ir.IntType(64))

    return types.int64(ptr), codegen


def _pointer_at(kind):
    @intrinsic
    def at(typingctx, addr):
        if not isinstance(addr, types.Integer):
            return None
        ret = types.CPointer(kind)

        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], context.get_value_type(ret))

        return ret(addr), codegen

    return at


_f64_at = _pointer_at(types.float64)
_i64_at = _pointer_at(types.int64)

_JIT = {"error_model": "numpy", "cache": True}


@numba.njit(**_JIT)
def _pointer(base: int, offset: int) -> int:
    """Return the pointer that sits at ``base + offset``, as an integer address."""
    return numba.carray(_i64_at(base + offset), 1)[0]


@numba.njit(**_JIT)
def _array(base: int, offset: int, n: int):
    """Return the float64 array whose pointer sits at ``base + offset`` (n entries)."""
    return numba.carray(_f64_at(_pointer(base, offset)), n)


@numba.njit(**_JIT)
def _block(m: int, i: int):
    """Return the block of model address ``m`` read through actuator ``i``'s dynprm, or an empty array."""
    prm = _array(m, M_DYNPRM, (i + 1) * NDYN)
    if prm[i * NDYN + 1] != TAG:
        return numba.carray(_f64_at(0), 0)
    blk = numba.carray(_f64_at(numba.int64(prm[i * NDYN])), SIZE)
    if blk[0] != TAG or blk[B_DYNPRM] != float(_pointer(m, M_DYNPRM)):
        return numba.carray(_f64_at(0), 0)
    return blk


@numba.njit(**_JIT)
def _muscle_block(m: int, i: int):
    blk = _block(m, i)
    if blk.size == 0 or blk[B_IS_MUSCLE + i] != 1.0:
        return numba.carray(_f64_at(0), 0)
    return blk


@numba.njit(**_JIT)
def _lengths(d: int, i: int) -> tuple[float, float]:
    return _array(d, D_LENGTH, i + 1)[i], _array(d, D_VELOCITY, i + 1)[i]


@numba.njit(**_JIT)
def _hyst(blk, d: int, i: int, ten_vel: float) -> float:
    """H of muscle ``i``: 1 - h tanh(d(dl)/dt / v_h) (rate model) or 1 - h z (Dahl model, state z)."""
    if blk[B_HMODEL] == DAHL:
        adr = numba.int64(blk[B_ACT + i])
        return dahl_factor(blk[B_H], _array(d, D_ACT, adr + A_DIM)[adr + S_Z])
    return hysteresis_factor(blk[B_H], blk[B_VH], -ten_vel)


@numba.cfunc(types.float64(types.voidptr, types.voidptr, types.int32), **_JIT)
def act_gain(m_ptr, d_ptr, i):
    """Actuator gain -Fbar(dl) H, N/Pa."""
    blk = _muscle_block(_address(m_ptr), i)
    if blk.size == 0:
        return math.nan
    d = _address(d_ptr)
    ten_len, ten_vel = _lengths(d, i)
    h = _hyst(blk, d, i, ten_vel)
    return -poly(blk[B_FA : B_FA + 4], blk[B_LM] - ten_len)[0] * h


@numba.cfunc(types.float64(types.voidptr, types.voidptr, types.int32), **_JIT)
def act_bias(m_ptr, d_ptr, i):
    """Actuator bias f(dl) H, N."""
    blk = _muscle_block(_address(m_ptr), i)
    if blk.size == 0:
        return math.nan
    d = _address(d_ptr)
    ten_len, ten_vel = _lengths(d, i)
    h = _hyst(blk, d, i, ten_vel)
    return poly(blk[B_FB : B_FB + 5], blk[B_LM] - ten_len)[0] * h


@numba.cfunc(types.float64(types.voidptr, types.voidptr, types.int32), **_JIT)
def act_dyn(m_ptr, d_ptr, i):
    """Spool, hysteresis and pressure rates of muscle ``i`` into ``act_dot``; returns dp/dt, Pa/s."""
    d = _address(d_ptr)
    blk = _muscle_block(_address(m_ptr), i)
    if blk.size == 0:
        return math.nan  # the actdim of a foreign model is unknown: nothing written
    adr = numba.int64(blk[B_ACT + i])
    act = _array(d, D_ACT, adr + A_DIM)
    act_dot = _array(d, D_ACT_DOT, adr + A_DIM)
    x = act[adr + S_X]
    v = act[adr + S_V]
    z = act[adr + S_Z]
    p = act[adr + S_P]
    command = _array(d, D_CTRL, i + 1)[i]
    mid, x_new, v_new = spool_step(
        blk[B_FULL : B_FULL + 4], blk[B_HALF : B_HALF + 4], 0.0, blk[B_VMAX], blk[B_STOP], x, v, command
    )
    ten_len, ten_vel = _lengths(d, i)
    c_fill, c_vent = path_conductances(
        mid, blk[B_CMAX], blk[B_CVENT], blk[B_CLOSED], blk[B_VMAX], blk[B_OVERLAP], blk[B_LEAK]
    )
    mdot = path_mass_flow(
        c_fill,
        c_vent,
        blk[B_B],
        blk[B_BVENT],
        blk[B_RHO0],
        blk[B_TREF],
        p,
        blk[B_SUPPLY],
        blk[B_EXHAUST],
        blk[B_TEMP],
    )
    u = blk[B_RT] * mdot
    p_dot = pressure_rate(
        blk[B_VA : B_VA + 4], blk[B_VB0], blk[B_VB1], blk[B_N], blk[B_LM] - ten_len, -ten_vel, p, u
    )
    dt = blk[B_DT]
    act_dot[adr + S_X] = (x_new - x) / dt
    act_dot[adr + S_V] = (v_new - v) / dt
    if blk[B_HMODEL] == DAHL:
        act_dot[adr + S_Z] = (dahl_step(z, -ten_vel * dt, blk[B_HLEN]) - z) / dt
    else:
        act_dot[adr + S_Z] = 0.0
    act_dot[adr + S_P] = p_dot
    return p_dot


@numba.cfunc(types.void(types.voidptr, types.voidptr), **_JIT)
def passive(m_ptr, d_ptr):
    """Add the Coulomb (carriage: and Stribeck) friction to ``qfrc_passive`` (twin models only)."""
    m = _address(m_ptr)
    if numba.carray(_i64_at(m + M_NU), 1)[0] < 1:
        return
    blk = _block(m, 0)
    if blk.size == 0:
        return
    d = _address(d_ptr)
    cart = numba.int64(blk[B_CART_DOF])
    hinge = numba.int64(blk[B_HINGE_DOF])
    n = max(cart, hinge) + 1
    qvel = _array(d, D_QVEL, n)
    qfrc = _array(d, D_QFRC_PASSIVE, n)
    qfrc[cart] += stribeck(qvel[cart], blk[B_CC], blk[B_CST], blk[B_VST], blk[B_CS])
    qfrc[hinge] += coulomb(qvel[hinge], blk[B_PC], blk[B_PS])


_ACT_TYPE = ctypes.CFUNCTYPE(ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int)
_PASSIVE_TYPE = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)

#: (act_dyn, act_gain, act_bias, passive) as ctypes function pointers (kept alive here).
CALLBACKS = (
    ctypes.cast(act_dyn.address, _ACT_TYPE),
    ctypes.cast(act_gain.address, _ACT_TYPE),
    ctypes.cast(act_bias.address, _ACT_TYPE),
    ctypes.cast(passive.address, _PASSIVE_TYPE),
)
#: Their addresses, to recognise them when MuJoCo hands them back.
ADDRESSES = (act_dyn.address, act_gain.address, act_bias.address, passive.address)


def _address_of(callback: object) -> int | None:
    if callback is None:
        return None
    if isinstance(callback, int):
        return callback
    try:
        return ctypes.cast(callback, ctypes.c_void_p).value
    except (TypeError, ctypes.ArgumentError):
        return None


def is_current(saved: tuple[object, object, object, object]) -> bool:
    """Tell whether ``saved`` (as :func:`pam_axis.twin.actuators.callbacks.current` gives it) are these."""
    if saved == CALLBACKS:  # MuJoCo hands back the very objects it was given
        return True
    return tuple(_address_of(c) for c in saved) == ADDRESSES
