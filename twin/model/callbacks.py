"""MuJoCo actuator callbacks of the pneumatic muscles, process-global, dispatching on the model object.

MuJoCo's ``mjcb_act_dyn``, ``mjcb_act_gain`` and ``mjcb_act_bias`` are global to the process: they fire for
every model with user actuators. Each twin registers its model with its :class:`MusclePhysics`; the callbacks
look the model up and delegate. A model with user actuators but no registered physics raises
:class:`UnregisteredModelError` (MuJoCo would otherwise silently give zero force and zero pressure rate).

Per muscle (actuator on the spatial tendon, act = ABSOLUTE pressure p in Pa, dl = l_M - tendon length):

- force (eq. 7 with hysteresis), MuJoCo's sign convention for tendon actuators is negative = pulling::

      actuator force = gain * p + bias = -(Fbar(dl) p - f(dl)) * H,   H = 1 - h tanh(d(dl)/dt / v_h)

  H < 1 while the muscle contracts (d(dl)/dt > 0) and > 1 while it is stretched: the loop is dissipative,
  +-h of the force (3 % by default). ``forcerange = (-F_max, 0)`` makes it tension only (F >= 0);
- pressure (eq. 6, volume eq. 5): dp/dt = pressure_rate(dl, d(dl)/dt, p, u), u = R_L T_0 mdot, with d(dl)/dt =
  -tendon velocity and mdot the ISO 6358 flow of the valve at the conductances of its current spool position
  (set by the twin before each plant step) between the supply (may change during a run) and the exhaust.

The callbacks are scalar Python (the :mod:`pam_axis.twin.physics.muscle` and
:mod:`pam_axis.twin.physics.valve` formulas, no numpy scalars): they run six times per ``mj_step``.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Iterator

import mujoco

from pam_axis.errors import RunError
from pam_axis.twin.params import PlantParameters
from pam_axis.twin.physics.muscle import force_coefficients, muscle_force, poly, pressure_rate
from pam_axis.twin.physics.valve import conductances, muscle_mass_flow

Callback = Callable[[mujoco.MjModel, mujoco.MjData, int], float] | None


class UnregisteredModelError(RunError):
    """A model with user actuators was stepped while no twin physics is registered for it."""


class MusclePhysics:
    """Force and pressure dynamics of the two muscles of one model (the per-model target of the callbacks).

    Parameters
    ----------
    model : mujoco.MjModel
        The compiled model (actuators ``muscle_left`` / ``muscle_right`` on their tendons).
    params : PlantParameters
        The true plant parameters.
    """

    def __init__(self, model: mujoco.MjModel, params: PlantParameters) -> None:
        mus, sup, val = params.muscle, params.supply, params.valve
        self.force_a, self.force_b = force_coefficients(mus)
        self.volume_a = tuple(mus.volume_a)
        self.volume_b0 = mus.volume_b0
        self.volume_b1 = mus.volume_b1
        self.n = mus.polytropic_exponent
        self.length = mus.length
        self.hysteresis = mus.hysteresis
        self.hysteresis_rate = mus.hysteresis_rate
        self.rt = sup.gas_constant * sup.temperature
        self.temperature = sup.temperature
        self.supply = sup.supply_pressure
        self.exhaust = sup.exhaust_pressure
        self.valve = val
        self.b = val.critical_ratio
        self.rho0 = val.reference_density
        self.t_ref = val.reference_temperature
        #: Actuator ids of the two muscles, by name.
        self.ids = {name: model.actuator(name).id for name in ("muscle_left", "muscle_right")}
        closed = conductances(
            val.closed_voltage,
            val.sonic_conductance,
            val.closed_voltage,
            val.max_voltage,
            val.overlap,
            val.leakage,
        )
        #: Sonic conductances (fill, vent) per actuator id, m^3/(s Pa), set from the spool before each step.
        self.c_fill = [closed[0]] * model.nu
        self.c_vent = [closed[1]] * model.nu
        self._data: mujoco.MjData | None = None
        self._length = self._velocity = self._act = None

    def bind(self, data: mujoco.MjData) -> None:
        """Cache the array views of the twin's own data (others are read through their attributes)."""
        self._data = data
        self._length, self._velocity, self._act = data.actuator_length, data.actuator_velocity, data.act

    def set_spool(self, actuator_id: int, spool_voltage: float) -> None:
        """Conductances of one valve at the spool position ``spool_voltage`` (V)."""
        val = self.valve
        fill, vent = conductances(
            spool_voltage,
            val.sonic_conductance,
            val.closed_voltage,
            val.max_voltage,
            val.overlap,
            val.leakage,
        )
        self.c_fill[actuator_id] = fill
        self.c_vent[actuator_id] = vent

    def _hyst(self, dl_rate: float) -> float:
        """H = 1 - h tanh(d(dl)/dt / v_h)."""
        if self.hysteresis == 0.0:
            return 1.0
        return 1.0 - self.hysteresis * math.tanh(dl_rate / self.hysteresis_rate)

    def gain(self, d: mujoco.MjData, i: int) -> float:
        """Actuator gain -Fbar(dl) H, N/Pa."""
        if d is self._data:
            ten_len, ten_vel = self._length.item(i), self._velocity.item(i)
        else:
            ten_len, ten_vel = d.actuator_length.item(i), d.actuator_velocity.item(i)
        return -poly(self.force_a, self.length - ten_len)[0] * self._hyst(-ten_vel)

    def bias(self, d: mujoco.MjData, i: int) -> float:
        """Actuator bias f(dl) H, N."""
        if d is self._data:
            ten_len, ten_vel = self._length.item(i), self._velocity.item(i)
        else:
            ten_len, ten_vel = d.actuator_length.item(i), d.actuator_velocity.item(i)
        return poly(self.force_b, self.length - ten_len)[0] * self._hyst(-ten_vel)

    def mass_flow(self, i: int, p: float) -> float:
        """Net mass flow into muscle ``i`` at pressure ``p`` through its valve, kg/s."""
        return muscle_mass_flow(
            self.c_fill[i],
            self.c_vent[i],
            self.b,
            self.rho0,
            self.t_ref,
            p,
            self.supply,
            self.exhaust,
            self.temperature,
        )

    def act_dot(self, d: mujoco.MjData, i: int) -> float:
        """Pressure rate of eq. (6), Pa/s."""
        if d is self._data:
            ten_len, ten_vel, p = self._length.item(i), self._velocity.item(i), self._act.item(i)
        else:
            ten_len, ten_vel, p = d.actuator_length.item(i), d.actuator_velocity.item(i), d.act.item(i)
        u = self.rt * self.mass_flow(i, p)
        return pressure_rate(
            self.volume_a, self.volume_b0, self.volume_b1, self.n, self.length - ten_len, -ten_vel, p, u
        )

    def tension(self, dl: float, dl_rate: float, p: float, max_force: float) -> float:
        """Muscle tension the plant applies, N (>= 0, <= ``max_force``): what the actuator force clamps to."""
        f = muscle_force(self.force_a, self.force_b, dl, p)[0] * self._hyst(dl_rate)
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


Saved = tuple[Callback, Callback, Callback]


def current() -> Saved:
    """Return the installed (act_dyn, act_gain, act_bias) callbacks."""
    return mujoco.get_mjcb_act_dyn(), mujoco.get_mjcb_act_gain(), mujoco.get_mjcb_act_bias()


def _set(saved: Saved) -> None:
    dyn, gain, bias = saved
    mujoco.set_mjcb_act_dyn(dyn)
    mujoco.set_mjcb_act_gain(gain)
    mujoco.set_mjcb_act_bias(bias)


def is_installed() -> bool:
    """Tell whether the pam-axis callbacks are the installed ones."""
    return current() == (_act_dyn, _act_gain, _act_bias)


def install() -> Saved:
    """Install the dispatching callbacks; return the previous ones (for :func:`uninstall`)."""
    previous = current()
    _set((_act_dyn, _act_gain, _act_bias))
    return previous


def uninstall(previous: Saved | None = None) -> None:
    """Restore ``previous`` callbacks (from :func:`install`), or clear all three."""
    _set(previous if previous is not None else (None, None, None))


@contextlib.contextmanager
def installed() -> Iterator[None]:
    """Context manager: the callbacks installed inside, the previous ones restored on exit."""
    previous = install()
    try:
        yield
    finally:
        uninstall(previous)


@contextlib.contextmanager
def suspended() -> Iterator[None]:
    """Context manager: no actuator callbacks inside (MuJoCo's compiler refuses them), restored on exit."""
    previous = current()
    _set((None, None, None))
    try:
        yield
    finally:
        _set(previous)
