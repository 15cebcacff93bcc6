r"""MuJoCo callbacks of the twin (muscles, valves, spools, friction): process-global, per-model dispatch.

MuJoCo's ``mjcb_act_dyn``, ``mjcb_act_gain``, ``mjcb_act_bias`` and ``mjcb_passive`` are global to the
process: they fire for every model. Each twin registers its model with its :class:`MusclePhysics`; the
callbacks look the model up and delegate. Two implementations of the same physics exist, chosen by
``physics``:

``"native"`` (default)
    numba ``cfunc``\\ s (:mod:`pam_axis.twin.actuators.native`) that read everything from the raw
    ``mjModel*`` / ``mjData*`` they are called with and the model's parameter block
    (:mod:`pam_axis.twin.actuators.block`): no Python, no GIL, safe on several threads at once
    (``mujoco.rollout``). A model without a block gets NaN.
``"python"``
    the readable reference below: scalar Python calling the :mod:`pam_axis.twin.physics` formulas. A model
    with user actuators but no registered physics raises :class:`UnregisteredModelError`.

Both evaluate exactly the same arithmetic; the tests hold them equal to 1e-12.

Per muscle actuator (on the spatial tendon; dl = l_M - tendon length; four activation states
``act = [x, x_dot, z, p]`` from its ``actuator_actadr``: spool position and velocity (V, V/s), Dahl
hysteresis state (1), ABSOLUTE pressure (Pa); ``ctrl`` = the valve command, V):

- force (eq. 7 with hysteresis), MuJoCo's sign convention for tendon actuators is negative = pulling::

      actuator force = gain * p + bias = -(Fbar(dl) p - f(dl)) * H

  with ``Muscle.hysteresis_model`` ``"rate"`` (default) H = 1 - h tanh(d(dl)/dt / v_h), or ``"dahl"``
  H = 1 - h z, z the Dahl state (:func:`pam_axis.twin.physics.muscle.dahl_step`). H < 1 while the muscle
  contracts (d(dl)/dt > 0) and > 1 while it is stretched: the loop is dissipative, +-h of the force (3 % by
  default). ``forcerange = (-F_max, 0)`` makes it tension only (F >= 0);
- Dahl state: the exact step over the plant step's contraction d(dl)/dt dt, as the rate
  ``(z_new - z) / dt`` (0 with the rate model: z stays 0);
- spool (:func:`pam_axis.twin.physics.spool.spool_step`): the exact zero-order-hold step of the
  second-order (or first-order) lag over the plant step, written as the rate ``(x_new - x) / dt`` that
  MuJoCo's explicit activation update turns into ``x_new``; the valve flow of the step is taken at the
  mid-step spool position;
- pressure (eq. 6, volume eq. 5): dp/dt = pressure_rate(dl, d(dl)/dt, p, u), u = R_L T_0 mdot, with
  d(dl)/dt = -tendon velocity and mdot the ISO 6358 flow of the valve at the conductances of the mid-step
  spool position between the supply (may change during a run) and the exhaust, the filling and the venting
  path each with its own C and b (:func:`pam_axis.twin.physics.valve.path_mass_flow`).

The act-dynamics callback writes the four rates into ``act_dot`` (MuJoCo's convention for ``actdim > 1``).
The passive callback adds the smoothed Coulomb friction (carriage: with its Stribeck term) of carriage and
pivot (:mod:`pam_axis.twin.physics.friction`) to ``qfrc_passive``; the viscous carriage friction is the
joint's damping.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator

import mujoco

from pam_axis.errors import InputError, RunError
from pam_axis.twin.actuators import block
from pam_axis.twin.params import PlantParameters
from pam_axis.twin.physics.friction import coulomb, stribeck
from pam_axis.twin.physics.muscle import (
    dahl_factor,
    dahl_step,
    force_coefficients,
    hysteresis_factor,
    muscle_force,
    poly,
    pressure_rate,
)
from pam_axis.twin.physics.spool import Spool, spool_step
from pam_axis.twin.physics.valve import path_conductances, path_mass_flow

Callback = Callable[..., float] | object | None
#: The two implementations of the callbacks.
PHYSICS = ("native", "python")
DEFAULT_PHYSICS = "native"


class UnregisteredModelError(RunError):
    """A model with user actuators was stepped while no twin physics is registered for it."""


def check_physics(physics: str) -> str:
    """Return ``physics`` if it names an implementation (:data:`PHYSICS`).

    Raises
    ------
    pam_axis.errors.InputError
        If it does not.
    """
    if physics not in PHYSICS:
        raise InputError(f"physics = {physics!r} must be one of {', '.join(PHYSICS)}")
    return physics


class MusclePhysics:
    """Muscles, valves, spools and friction of one model (the per-model target of the callbacks).

    Parameters
    ----------
    model : the compiled model (actuators ``muscle_left`` / ``muscle_right`` on their tendons).
    params : the true plant parameters.

    Attributes
    ----------
    block : the parameter block of the native callbacks (:func:`pam_axis.twin.actuators.block.pack`),
        attached to the model; kept here so that it lives as long as the physics.
    """

    def __init__(self, model: mujoco.MjModel, params: PlantParameters) -> None:
        mus, sup, val, fr = params.muscle, params.supply, params.valve, params.friction
        self.force_a, self.force_b = force_coefficients(mus)
        self.volume_a = tuple(mus.volume_a)
        self.volume_b0 = mus.volume_b0
        self.volume_b1 = mus.volume_b1
        self.n = mus.polytropic_exponent
        self.length = mus.length
        self.hysteresis = mus.hysteresis
        self.hysteresis_rate = mus.hysteresis_rate
        self.dahl = mus.hysteresis_model == "dahl"
        self.hysteresis_length = mus.hysteresis_length
        self.rt = sup.gas_constant * sup.temperature
        self.temperature = sup.temperature
        self._supply = sup.supply_pressure
        self.exhaust = sup.exhaust_pressure
        self.valve = val
        self.b = val.critical_ratio
        self.c_vent = val.vent_conductance
        self.b_vent = val.vent_ratio
        self.rho0 = val.reference_density
        self.t_ref = val.reference_temperature
        self.dt = params.simulation.timestep
        spool = Spool(val, self.dt)
        self.spool_full, self.spool_half = spool.full_step, spool.half_step
        self.spool_hi = val.max_voltage
        self.spool_stop_tol = spool.stop_tolerance
        self.carriage_coulomb = fr.carriage_coulomb
        self.carriage_smoothing = fr.carriage_smoothing
        self.carriage_stribeck = fr.carriage_stribeck
        self.stribeck_velocity = fr.stribeck_velocity
        self.pivot_coulomb = fr.pivot_coulomb
        self.pivot_smoothing = fr.pivot_smoothing
        #: Actuator ids of the two muscles, by name.
        self.ids = {name: model.actuator(name).id for name in block.MUSCLES}
        #: First activation state of each actuator (by id).
        self.act_address = [int(a) for a in model.actuator_actadr]
        self.carriage_dof = int(model.joint("carriage_slide").dofadr[0])
        self.hinge_dof = int(model.joint("rocker_hinge").dofadr[0])
        self.block = block.pack(model, params)
        block.attach(model, self.block)

    @property
    def supply(self) -> float:
        """Supply pressure, Pa (absolute)."""
        return self._supply

    @supply.setter
    def supply(self, value: float) -> None:
        self._supply = float(value)
        self.block[block.OFFSET["supply_pressure"]] = self._supply

    def _hyst(self, dl_rate: float, z: float) -> float:
        """H = 1 - h tanh(d(dl)/dt / v_h) (rate model), or H = 1 - h z (Dahl model, state z)."""
        if self.dahl:
            return dahl_factor(self.hysteresis, z)
        return hysteresis_factor(self.hysteresis, self.hysteresis_rate, dl_rate)

    def _dahl_state(self, d: mujoco.MjData, i: int) -> float:
        """Return the Dahl hysteresis state z of actuator ``i`` (0 with the rate model)."""
        return d.act.item(self.act_address[i] + block.ACT_HYSTERESIS)

    def gain(self, d: mujoco.MjData, i: int) -> float:
        """Actuator gain -Fbar(dl) H, N/Pa."""
        ten_len, ten_vel = d.actuator_length.item(i), d.actuator_velocity.item(i)
        return -poly(self.force_a, self.length - ten_len)[0] * self._hyst(-ten_vel, self._dahl_state(d, i))

    def bias(self, d: mujoco.MjData, i: int) -> float:
        """Actuator bias f(dl) H, N."""
        ten_len, ten_vel = d.actuator_length.item(i), d.actuator_velocity.item(i)
        return poly(self.force_b, self.length - ten_len)[0] * self._hyst(-ten_vel, self._dahl_state(d, i))

    def mass_flow(self, spool_voltage: float, p: float) -> float:
        """Net mass flow into a muscle at pressure ``p`` through its valve at the spool position, kg/s."""
        val = self.valve
        c_fill, c_vent = path_conductances(
            spool_voltage,
            val.sonic_conductance,
            self.c_vent,
            val.closed_voltage,
            val.max_voltage,
            val.overlap,
            val.leakage,
        )
        return path_mass_flow(
            c_fill,
            c_vent,
            self.b,
            self.b_vent,
            self.rho0,
            self.t_ref,
            p,
            self._supply,
            self.exhaust,
            self.temperature,
        )

    def act_dot(self, d: mujoco.MjData, i: int) -> float:
        """Write the spool, hysteresis and pressure rates of muscle ``i`` into ``d.act_dot``; return dp/dt."""
        adr = self.act_address[i]
        act = d.act
        x = act.item(adr + block.ACT_SPOOL)
        v = act.item(adr + block.ACT_SPOOL_RATE)
        z = act.item(adr + block.ACT_HYSTERESIS)
        p = act.item(adr + block.ACT_PRESSURE)
        mid, x_new, v_new = spool_step(
            self.spool_full, self.spool_half, 0.0, self.spool_hi, self.spool_stop_tol, x, v, d.ctrl.item(i)
        )
        ten_len, ten_vel = d.actuator_length.item(i), d.actuator_velocity.item(i)
        u = self.rt * self.mass_flow(mid, p)
        p_dot = pressure_rate(
            self.volume_a, self.volume_b0, self.volume_b1, self.n, self.length - ten_len, -ten_vel, p, u
        )
        act_dot = d.act_dot
        act_dot[adr + block.ACT_SPOOL] = (x_new - x) / self.dt
        act_dot[adr + block.ACT_SPOOL_RATE] = (v_new - v) / self.dt
        if self.dahl:
            z_new = dahl_step(z, -ten_vel * self.dt, self.hysteresis_length)
            act_dot[adr + block.ACT_HYSTERESIS] = (z_new - z) / self.dt
        else:
            act_dot[adr + block.ACT_HYSTERESIS] = 0.0
        act_dot[adr + block.ACT_PRESSURE] = p_dot
        return p_dot

    def friction(self, d: mujoco.MjData) -> tuple[float, float]:
        """(carriage force N, pivot torque N m) of the Coulomb (and Stribeck) friction at the velocities."""
        qvel = d.qvel
        return (
            stribeck(
                qvel.item(self.carriage_dof),
                self.carriage_coulomb,
                self.carriage_stribeck,
                self.stribeck_velocity,
                self.carriage_smoothing,
            ),
            coulomb(qvel.item(self.hinge_dof), self.pivot_coulomb, self.pivot_smoothing),
        )

    def passive(self, d: mujoco.MjData) -> None:
        """Add the Coulomb friction to ``d.qfrc_passive``."""
        f_c, f_p = self.friction(d)
        qfrc = d.qfrc_passive
        qfrc[self.carriage_dof] += f_c
        qfrc[self.hinge_dof] += f_p

    def tension(self, dl: float, dl_rate: float, p: float, max_force: float, z: float = 0.0) -> float:
        """Muscle tension the plant applies, N (>= 0, <= ``max_force``): what the actuator force clamps to.

        ``z`` is the muscle's Dahl hysteresis state (used by the Dahl model only).
        """
        f = muscle_force(self.force_a, self.force_b, dl, p)[0] * self._hyst(dl_rate, z)
        return min(max(f, 0.0), max_force)


#: model -> its physics. Keyed by the model object (hashable by identity).
_REGISTRY: dict[mujoco.MjModel, MusclePhysics] = {}


def register(model: mujoco.MjModel, physics: MusclePhysics) -> None:
    """Make the callbacks serve ``model`` with ``physics``."""
    _REGISTRY[model] = physics


def unregister(model: mujoco.MjModel) -> None:
    """Forget ``model`` (no error if it was not registered)."""
    _REGISTRY.pop(model, None)


def physics_of(model: mujoco.MjModel) -> MusclePhysics:
    """Return the registered physics of ``model``."""
    phys = _REGISTRY.get(model)
    if phys is None:
        raise UnregisteredModelError(
            "a model with user actuators was evaluated but no twin physics is registered for it "
            "(build it through pam_axis.twin.plant.Twin, or uninstall the pam-axis callbacks)"
        )
    return phys


def _act_dyn(m: mujoco.MjModel, d: mujoco.MjData, i: int) -> float:
    phys = _REGISTRY.get(m)
    if phys is None:
        phys = physics_of(m)
    return phys.act_dot(d, i)


def _act_gain(m: mujoco.MjModel, d: mujoco.MjData, i: int) -> float:
    phys = _REGISTRY.get(m)
    if phys is None:
        phys = physics_of(m)
    return phys.gain(d, i)


def _act_bias(m: mujoco.MjModel, d: mujoco.MjData, i: int) -> float:
    phys = _REGISTRY.get(m)
    if phys is None:
        phys = physics_of(m)
    return phys.bias(d, i)


def _passive(m: mujoco.MjModel, d: mujoco.MjData) -> None:
    phys = _REGISTRY.get(m)
    if phys is not None:  # fires for every model in the process: other models get nothing
        phys.passive(d)


#: (act_dyn, act_gain, act_bias, passive).
Saved = tuple[Callback, Callback, Callback, Callback]
_NONE: Saved = (None, None, None, None)
_PYTHON: Saved = (_act_dyn, _act_gain, _act_bias, _passive)


#: The compile unit (:func:`pam_axis._kernel_cache.compile_lock`) of the native callbacks.
TWIN_UNIT = "twin"


def callbacks_of(physics: str = DEFAULT_PHYSICS) -> Saved:
    """Return the (act_dyn, act_gain, act_bias, passive) callbacks of ``physics`` (native: ctypes)."""
    if check_physics(physics) == "python":
        return _PYTHON
    from pam_axis import _kernel_cache

    with _kernel_cache.compile_lock(TWIN_UNIT):
        from pam_axis.twin.actuators import native  # compiled (or loaded from the cache) on first use

    return native.CALLBACKS


def current() -> Saved:
    """Return the installed (act_dyn, act_gain, act_bias, passive) callbacks."""
    return (
        mujoco.get_mjcb_act_dyn(),
        mujoco.get_mjcb_act_gain(),
        mujoco.get_mjcb_act_bias(),
        mujoco.get_mjcb_passive(),
    )


def _set(saved: Saved) -> None:
    dyn, gain, bias, passive = saved
    mujoco.set_mjcb_act_dyn(dyn)
    mujoco.set_mjcb_act_gain(gain)
    mujoco.set_mjcb_act_bias(bias)
    mujoco.set_mjcb_passive(passive)


def installed_physics() -> str | None:
    """Return the installed implementation (``"native"`` / ``"python"``), or None."""
    now = current()
    if now == _PYTHON:
        return "python"
    native = sys.modules.get("pam_axis.twin.actuators.native")
    if native is not None and native.is_current(now):
        return "native"
    return None


def is_installed() -> bool:
    """Tell whether pam-axis callbacks (either implementation) are the installed ones."""
    return installed_physics() is not None


def install(physics: str = DEFAULT_PHYSICS) -> Saved:
    """Install the dispatching callbacks of ``physics``; return the previous ones (for :func:`uninstall`)."""
    chosen = callbacks_of(physics)
    previous = current()
    _set(chosen)
    return previous


def uninstall(previous: Saved | None = None) -> None:
    """Restore ``previous`` callbacks (from :func:`install`), or clear all four."""
    _set(previous if previous is not None else _NONE)


@contextlib.contextmanager
def installed(physics: str = DEFAULT_PHYSICS) -> Iterator[None]:
    """Context manager: the callbacks of ``physics`` installed inside, the previous ones restored on exit."""
    previous = install(physics)
    try:
        yield
    finally:
        uninstall(previous)


@contextlib.contextmanager
def suspended() -> Iterator[None]:
    """Context manager: no callbacks inside (MuJoCo's compiler refuses act callbacks), restored on exit."""
    previous = current()
    _set(_NONE)
    try:
        yield
    finally:
        _set(previous)
