"""The per-model parameter block the compiled callbacks read: one float64 vector per twin model.

The native callbacks (:mod:`pam_axis.twin.actuators.native`) get only raw ``mjModel*`` / ``mjData*`` pointers.
Each twin model carries the address of its block in the ``dynprm`` of its muscle actuators (MuJoCo leaves
the dynamics parameters of ``dyntype="user"`` actuators to the user): ``dynprm[0]`` holds the address,
``dynprm[1]`` the tag :data:`TAG`. The block starts with the same tag and the address of the model's own
``actuator_dynprm`` array (the public address of its data, :func:`dynprm_address`; a model's arrays live as
long as the model and a copy gets arrays of its own), so a model that was not registered (or a copy of a
registered one) is recognised and gets no physics.

The block is read-only while MuJoCo steps (the per-trajectory state - pressures, spools and the Dahl
hysteresis states - lives in ``mjData.act``), so any number of threads may step datas of one model at once.
The layout is declared once in :data:`LAYOUT` (a :class:`pam_axis.packed.Layout`); :data:`OFFSET` gives each
entry's index.
"""

from __future__ import annotations

import mujoco
import numpy as np

from pam_axis.errors import InputError
from pam_axis.packed import Layout
from pam_axis.twin.params import PlantParameters
from pam_axis.twin.physics.muscle import force_coefficients
from pam_axis.twin.physics.spool import Spool

#: Marks a pam-axis block and the dynprm that points at one (an arbitrary, exactly representable number).
TAG = 7.0368744177664e13 + 1234.5
#: Most actuators a twin model may have (per-actuator entries are indexed by actuator id).
MAX_ACTUATORS = 8
#: Activation states of one muscle actuator, in ``mjData.act`` order from its ``actuator_actadr``:
#: spool position (V), spool velocity (V/s), Dahl hysteresis state (1, in [-1, 1]; stays 0 with the rate
#: hysteresis), pressure (Pa, last: MuJoCo's force is gain * the last one).
ACT_SPOOL, ACT_SPOOL_RATE, ACT_HYSTERESIS, ACT_PRESSURE = 0, 1, 2, 3
ACT_DIM = 4
#: ``hysteresis_model`` in the block: the index of ``Muscle.hysteresis_model`` in
#: :data:`pam_axis.twin.params.HYSTERESIS_MODELS`.
HYSTERESIS_RATE, HYSTERESIS_DAHL = 0.0, 1.0

#: The block's entries: (name, length), in order.
LAYOUT = Layout(
    (
        ("tag", 1),
        (
            "dynprm_address",
            1,
        ),  # the address of the model's actuator_dynprm array: which model the block is for
        ("is_muscle", MAX_ACTUATORS),  # 1.0 for the muscle actuators, by actuator id
        ("act_address", MAX_ACTUATORS),  # actuator_actadr, by actuator id
        ("carriage_dof", 1),
        ("hinge_dof", 1),
        ("timestep", 1),
        # muscle, eq. (5)-(7)
        ("muscle_length", 1),
        ("force_a", 4),
        ("force_b", 5),
        ("volume_a", 4),
        ("volume_b0", 1),
        ("volume_b1", 1),
        ("polytropic_exponent", 1),
        ("hysteresis", 1),
        ("hysteresis_rate", 1),
        ("hysteresis_model", 1),  # HYSTERESIS_RATE or HYSTERESIS_DAHL
        ("hysteresis_length", 1),
        # supply and valve (ISO 6358)
        ("rt", 1),
        ("temperature", 1),
        ("supply_pressure", 1),
        ("exhaust_pressure", 1),
        ("sonic_conductance", 1),
        ("critical_ratio", 1),
        ("vent_sonic_conductance", 1),  # the venting path's (the filling path's if not given)
        ("vent_critical_ratio", 1),
        ("reference_density", 1),
        ("reference_temperature", 1),
        ("closed_voltage", 1),
        ("max_voltage", 1),
        ("overlap", 1),
        ("leakage", 1),
        # spool: exact step about equilibrium over the plant step (a11 a12 a21 a22) and over half of it
        ("spool_full", 4),
        ("spool_half", 4),
        ("spool_stop_tolerance", 1),
        # Coulomb friction (plant only)
        ("carriage_coulomb", 1),
        ("carriage_smoothing", 1),
        ("carriage_stribeck", 1),
        ("stribeck_velocity", 1),
        ("pivot_coulomb", 1),
        ("pivot_smoothing", 1),
    )
)

#: Index of each entry of :data:`LAYOUT`.
OFFSET = LAYOUT.offset
#: Length of a block.
SIZE = LAYOUT.size
#: The muscle actuators, by name.
MUSCLES = ("muscle_left", "muscle_right")


def dynprm_address(model: mujoco.MjModel) -> int:
    """Return the address of ``model``'s ``actuator_dynprm`` array (what the ``mjModel`` field points at)."""
    return int(model.actuator_dynprm.ctypes.data)


def pack(model: mujoco.MjModel, params: PlantParameters) -> np.ndarray:
    """Pack the block of ``model`` (from ``params``): every number the callbacks need, in :data:`LAYOUT`."""
    if model.nu > MAX_ACTUATORS:
        raise InputError(f"a twin model has at most {MAX_ACTUATORS} actuators, this one {model.nu}")
    blk = np.zeros(SIZE)
    o = OFFSET
    mus, sup, val, fr, sim = params.muscle, params.supply, params.valve, params.friction, params.simulation
    blk[o["tag"]] = TAG
    blk[o["dynprm_address"]] = float(dynprm_address(model))
    for name in MUSCLES:
        act = model.actuator(name)
        blk[o["is_muscle"] + act.id] = 1.0
        blk[o["act_address"] + act.id] = float(model.actuator_actadr[act.id])
    blk[o["carriage_dof"]] = float(model.joint("carriage_slide").dofadr[0])
    blk[o["hinge_dof"]] = float(model.joint("rocker_hinge").dofadr[0])
    blk[o["timestep"]] = sim.timestep
    fa, fb = force_coefficients(mus)
    blk[o["muscle_length"]] = mus.length
    blk[o["force_a"] : o["force_a"] + 4] = fa
    blk[o["force_b"] : o["force_b"] + 5] = fb
    blk[o["volume_a"] : o["volume_a"] + 4] = mus.volume_a
    blk[o["volume_b0"]] = mus.volume_b0
    blk[o["volume_b1"]] = mus.volume_b1
    blk[o["polytropic_exponent"]] = mus.polytropic_exponent
    blk[o["hysteresis"]] = mus.hysteresis
    blk[o["hysteresis_rate"]] = mus.hysteresis_rate
    dahl = mus.hysteresis_model == "dahl"
    blk[o["hysteresis_model"]] = HYSTERESIS_DAHL if dahl else HYSTERESIS_RATE
    blk[o["hysteresis_length"]] = mus.hysteresis_length
    blk[o["rt"]] = sup.gas_constant * sup.temperature
    blk[o["temperature"]] = sup.temperature
    blk[o["supply_pressure"]] = sup.supply_pressure
    blk[o["exhaust_pressure"]] = sup.exhaust_pressure
    blk[o["sonic_conductance"]] = val.sonic_conductance
    blk[o["critical_ratio"]] = val.critical_ratio
    blk[o["vent_sonic_conductance"]] = val.vent_conductance
    blk[o["vent_critical_ratio"]] = val.vent_ratio
    blk[o["reference_density"]] = val.reference_density
    blk[o["reference_temperature"]] = val.reference_temperature
    blk[o["closed_voltage"]] = val.closed_voltage
    blk[o["max_voltage"]] = val.max_voltage
    blk[o["overlap"]] = val.overlap
    blk[o["leakage"]] = val.leakage
    spool = Spool(val, sim.timestep)
    blk[o["spool_full"] : o["spool_full"] + 4] = spool.full_step
    blk[o["spool_half"] : o["spool_half"] + 4] = spool.half_step
    blk[o["spool_stop_tolerance"]] = spool.stop_tolerance
    blk[o["carriage_coulomb"]] = fr.carriage_coulomb
    blk[o["carriage_smoothing"]] = fr.carriage_smoothing
    blk[o["carriage_stribeck"]] = fr.carriage_stribeck
    blk[o["stribeck_velocity"]] = fr.stribeck_velocity
    blk[o["pivot_coulomb"]] = fr.pivot_coulomb
    blk[o["pivot_smoothing"]] = fr.pivot_smoothing
    return blk


def attach(model: mujoco.MjModel, blk: np.ndarray) -> None:
    """Point the muscle actuators' ``dynprm`` of ``model`` at ``blk`` (which must outlive the model's use)."""
    if blk.dtype != np.float64 or not blk.flags.c_contiguous or blk.size != SIZE:
        raise InputError("a parameter block is a contiguous float64 vector of block.SIZE entries")
    if blk[OFFSET["dynprm_address"]] != float(dynprm_address(model)):
        raise InputError("this block was packed for another model")
    for name in MUSCLES:
        prm = model.actuator(name).dynprm
        prm[0] = float(blk.ctypes.data)
        prm[1] = TAG


def detach(model: mujoco.MjModel) -> None:
    """Remove the block address from ``model`` (its native callbacks then give NaN)."""
    for name in MUSCLES:
        prm = model.actuator(name).dynprm
        prm[0] = 0.0
        prm[1] = 0.0
