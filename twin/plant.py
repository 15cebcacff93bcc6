"""The digital twin: the MuJoCo model of the axis with its muscles, valves, friction and sensors.

Usage::

    twin = Twin(PlantParameters(), seed=0)
    with twin:                                   # installs the MuJoCo callbacks, restores them on exit
        p_l, p_r = twin.equilibrium_pressures(z=-0.33, p_mean=4e5)
        twin.reset(z=-0.33, p_left=p_l, p_right=p_r)
        reading = twin.sensors()
        twin.step((v_left, v_right))             # one control period, voltages held

One control period (2 ms) is ONE call ``mj_step(model, data, nstep=Simulation.substeps)`` with the valve
commands in ``ctrl``: the valve spools (exact over each plant step, flow at the mid-step spool position), the
muscles' pressure dynamics and force and the Coulomb friction all run inside MuJoCo through its callbacks
(:mod:`pam_axis.twin.actuators.callbacks`): compiled by default (``physics="native"``), or the readable Python
reference (``physics="python"``), which gives the same numbers.
"""

from __future__ import annotations

import collections
import dataclasses
import math
import weakref
from collections.abc import Sequence

import mujoco
import numpy as np

from pam_axis.errors import InputError, RunError
from pam_axis.twin.actuators import block, callbacks
from pam_axis.twin.actuators.callbacks import MusclePhysics
from pam_axis.twin.model.builder import build_model, split_carriage_mass
from pam_axis.twin.params import PlantParameters
from pam_axis.twin.physics import kinematics
from pam_axis.twin.physics.muscle import force_coefficients, muscle_force, poly
from pam_axis.twin.readings import SensorReading, TrueState
from pam_axis.twin.sensors import SensorModel

#: The chain counts as apart above this distance between head bearing and carriage, m.
CHAIN_LIMIT = 1.0e-3
#: MuJoCo warnings that mean the step went wrong (the model disables MuJoCo's auto-reset, so the state and
#: the sim time are kept for the error message).
_FATAL_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADCTRL,
)
_FATAL_WARNING_INDEX = tuple((int(w), w.name) for w in _FATAL_WARNINGS)
#: MuJoCo's last warning texts in this process (newest last). MuJoCo would print each on stderr and append it
#: to ``MUJOCO_LOG.TXT`` in the working directory; the plant reports a failed step itself, from the warning
#: counters of its data (``_FATAL_WARNINGS``), as one line naming the sim time.
MUJOCO_WARNINGS: collections.deque[str] = collections.deque(maxlen=16)


def _keep_warning(message: str) -> None:
    MUJOCO_WARNINGS.append(str(message))


mujoco.set_mju_user_warning(_keep_warning)


def _forget(model: mujoco.MjModel) -> None:
    """Forget a twin's model: it no longer gets physics (its parameter block is freed with it)."""
    callbacks.unregister(model)
    block.detach(model)


#: The MuJoCo state a twin's trajectory is carried in (time, joints, spools, hysteresis, pressures, ...).
STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS


class TwinError(RunError):
    """The twin's state became invalid (non-finite, chain apart, carriage past an end stop)."""


class Twin:
    """MuJoCo digital twin of the pneumatic-muscle linear axis.

    Parameters
    ----------
    params : the true plant parameters.
    seed : seed of the sensor noise.
    filename : MJCF file to build from (``linear_axis.xml`` or ``scene.xml``).
    physics : which implementation of the callbacks ``with twin:`` installs: ``"native"`` (compiled, default)
        or ``"python"`` (the reference).
    """

    def __init__(
        self,
        params: PlantParameters | None = None,
        seed: int = 0,
        filename: str = "linear_axis.xml",
        physics: str = callbacks.DEFAULT_PHYSICS,
    ) -> None:
        self.implementation = callbacks.check_physics(physics)
        self.params = params if params is not None else PlantParameters()
        self.model = build_model(self.params, filename)
        self.data = mujoco.MjData(self.model)
        self.physics = MusclePhysics(self.model, self.params)
        callbacks.register(self.model, self.physics)
        weakref.finalize(self, _forget, self.model)
        #: The callback module (``install()`` / ``uninstall()``), e.g. for pool-worker initialisers.
        self.callbacks = callbacks
        self._saved: list[callbacks.Saved] = []

        m, d = self.model, self.data
        self._act_ids = (m.actuator("muscle_left").id, m.actuator("muscle_right").id)
        adr = [int(m.actuator_actadr[i]) for i in self._act_ids]
        #: Indices into ``data.act`` of the spool positions and the pressures (left, right).
        self._spool_adr = (adr[0] + block.ACT_SPOOL, adr[1] + block.ACT_SPOOL)
        self._spool_rate_adr = (adr[0] + block.ACT_SPOOL_RATE, adr[1] + block.ACT_SPOOL_RATE)
        self._p_adr = (adr[0] + block.ACT_PRESSURE, adr[1] + block.ACT_PRESSURE)
        #: ... and of the Dahl hysteresis states (0 and kept there with the rate hysteresis model).
        self._hyst_adr = (adr[0] + block.ACT_HYSTERESIS, adr[1] + block.ACT_HYSTERESIS)
        self._ten_ids = (m.tendon("muscle_left").id, m.tendon("muscle_right").id)
        self._hinge_q = m.joint("rocker_hinge").qposadr[0]
        self._slide_q = m.joint("head_slide").qposadr[0]
        self._cart_q = m.joint("carriage_slide").qposadr[0]
        self._hinge_v = m.joint("rocker_hinge").dofadr[0]
        self._slide_v = m.joint("head_slide").dofadr[0]
        self._cart_v = m.joint("carriage_slide").dofadr[0]
        self._carriage_body = m.body("carriage").id
        self._slider_body = m.body("head_slider").id
        self._bearing_site = m.site("head_bearing").id
        self._qpos, self._qvel, self._act, self._ctrl = d.qpos, d.qvel, d.act, d.ctrl
        # Views into the data the per-period check reads (the data lives as long as the twin).
        self._bearing_xpos = d.site_xpos[self._bearing_site]
        self._carriage_xpos = d.xpos[self._carriage_body]
        self._warning_counts = d.warning.number

        sim = self.params.simulation
        self.substeps = sim.substeps
        self._sensors = SensorModel(self.params.sensors, seed)
        self._force_a, self._force_b = force_coefficients(self.params.muscle)
        self.reset(0.0, 4.0e5, 4.0e5)

    # ------------------------------------------------------------------ context: the callbacks
    def __enter__(self) -> Twin:
        self._saved.append(callbacks.install(self.implementation))
        return self

    def __exit__(self, *exc: object) -> None:
        callbacks.uninstall(self._saved.pop())

    # ------------------------------------------------------------------ properties
    @property
    def time(self) -> float:
        """Sim time, s."""
        return float(self.data.time)

    @property
    def carriage_mass(self) -> float:
        """The carriage mass m_C in the model (carriage body + head slider), kg."""
        m = self.model
        return float(m.body_mass[self._carriage_body] + m.body_mass[self._slider_body])

    @property
    def supply_pressure(self) -> float:
        """Current supply pressure, Pa (absolute)."""
        return self.physics.supply

    # ------------------------------------------------------------------ statics and reset
    def gravity_torque_coefficient(self) -> float:
        """(m_R s_R + m_A l_A) g, N m: the destabilising gravity term of eq. (1) is this times sin(phi)."""
        mech = self.params.mechanics
        return (mech.rocker_mass * mech.rocker_com + mech.rod_mass * mech.mount_height) * mech.gravity

    def moment_arms(self, phi: float) -> tuple[float, float]:
        """Moment arms d(dl_i)/dphi, m/rad: tension F_i puts the torque F_i d(dl_i)/dphi on the rocker.

        Parameters
        ----------
        phi : float
            Rocker angle, rad.
        """
        mech = self.params.mechanics
        a = self.params.frame_mount_offset
        arms = []
        for side in (kinematics.LEFT, kinematics.RIGHT):
            _, d1, _ = kinematics.contraction(
                phi, self.params.muscle.length, mech.mount_height, a, mech.rocker_mount_offset, side
            )
            arms.append(d1)
        return arms[0], arms[1]

    def contractions(self, phi: float) -> tuple[float, float]:
        """Contraction lengths dl_i(phi) of eq. (4), m.

        Parameters
        ----------
        phi : float
            Rocker angle, rad.
        """
        mech = self.params.mechanics
        a = self.params.frame_mount_offset
        return tuple(  # type: ignore[return-value]
            kinematics.contraction(
                phi, self.params.muscle.length, mech.mount_height, a, mech.rocker_mount_offset, side
            )[0]
            for side in (kinematics.LEFT, kinematics.RIGHT)
        )

    def equilibrium_pressures(self, z: float, p_mean: float) -> tuple[float, float]:
        """Absolute pressures (p_left, p_right) with mean ``p_mean`` that hold the true plant at rest at z.

        Torque balance at rest (eq. 1 with phi_dot = 0, no friction, no hysteresis at rest):
        sum_i (Fbar_i p_i - f_i) d(dl_i)/dphi + (m_R s_R + m_A l_A) g sin(phi) = 0, p_l + p_r = 2 p_mean.

        Parameters
        ----------
        z : float
            Carriage position, m.
        p_mean : float
            Mean absolute pressure (p_l + p_r) / 2, Pa.

        Raises
        ------
        InputError
            If ``z`` is outside the end stops, or the pressures needed leave the supply range or a
            muscle slack (an :class:`~pam_axis.errors.InputError` is a ``ValueError``).
        """
        self._check_position(z)
        phi = kinematics.rocker_angle(z, self.params.mechanics.lever_length)
        r_l, r_r = self.moment_arms(phi)
        dl_l, dl_r = self.contractions(phi)
        fa, fb = self._force_a, self._force_b
        g_l, g_r = poly(fa, dl_l)[0] * r_l, poly(fa, dl_r)[0] * r_r
        rhs = (
            poly(fb, dl_l)[0] * r_l
            + poly(fb, dl_r)[0] * r_r
            - self.gravity_torque_coefficient() * math.sin(phi)
        )
        # g_l p_l + g_r p_r = rhs, p_l + p_r = 2 p_mean
        p_l = (rhs - g_r * 2.0 * p_mean) / (g_l - g_r)
        p_r = 2.0 * p_mean - p_l
        sup = self.params.supply
        for name, p, dl in (("left", p_l, dl_l), ("right", p_r, dl_r)):
            if not sup.exhaust_pressure <= p <= self.physics.supply:
                raise InputError(
                    f"holding z = {z} m at a mean pressure of {p_mean} Pa needs p_{name} = {p:.6g} Pa, "
                    f"outside {sup.exhaust_pressure:.6g}..{self.physics.supply:.6g} Pa"
                )
            if muscle_force(fa, fb, dl, p)[0] <= 0.0:
                raise InputError(f"holding z = {z} m at {p_mean} Pa leaves the {name} muscle slack")
        return p_l, p_r

    def reset(
        self,
        z: float = 0.0,
        p_left: float = 4.0e5,
        p_right: float = 4.0e5,
        z_dot: float = 0.0,
        spools: tuple[tuple[float, float], tuple[float, float]] | None = None,
        hysteresis: tuple[float, float] | None = None,
    ) -> None:
        """Put the plant at carriage position ``z`` with the given absolute muscle pressures.

        All three joints are set consistently (phi = atan(z / l), head slider at l / cos(phi)), their rates
        from the carriage velocity ``z_dot`` (default 0: at rest; phi_dot = z_dot cos^2(phi) / l), the spools
        (left, right) at ``spools`` = ((position, rate), (position, rate)) in V and V/s (default at rest at
        the closed voltage), time zero; the chain is checked closed.

        Parameters
        ----------
        z : float
            Carriage position, m.
        p_left, p_right : float
            Absolute muscle pressures, Pa.
        z_dot : float, optional
            Carriage velocity, m/s (default 0: at rest).
        spools : tuple, optional
            ((position, rate), (position, rate)) of the left and right spool, V and V/s
            (default at rest at the closed voltage).
        hysteresis : tuple, optional
            The Dahl hysteresis states (left, right), each in [-1, 1] (default 0: on the virgin curve).
        """
        self._check_position(z)
        for name, p in (("p_left", p_left), ("p_right", p_right)):
            if not (math.isfinite(p) and p > 0.0):
                raise InputError(f"{name} = {p!r} Pa must be a finite absolute pressure > 0")
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        lever = self.params.mechanics.lever_length
        phi = kinematics.rocker_angle(z, lever)
        d.qpos[self._hinge_q] = phi
        d.qpos[self._slide_q] = lever / math.cos(phi) - lever
        d.qpos[self._cart_q] = z
        if z_dot != 0.0:
            if not math.isfinite(z_dot):
                raise InputError(f"z_dot = {z_dot!r} m/s must be finite")
            c = math.cos(phi)
            phi_dot = z_dot * c * c / lever
            d.qvel[self._hinge_v] = phi_dot
            d.qvel[self._slide_v] = lever * math.sin(phi) / (c * c) * phi_dot
            d.qvel[self._cart_v] = z_dot
        closed = self.params.valve.closed_voltage
        if spools is None:
            spools = ((closed, 0.0), (closed, 0.0))
        vmax = self.params.valve.max_voltage
        for i in range(2):
            position, rate = (float(x) for x in spools[i])
            if not (math.isfinite(position) and math.isfinite(rate)):
                raise InputError(f"spool state {spools[i]!r} (V, V/s) must be finite")
            d.act[self._p_adr[i]] = (p_left, p_right)[i]
            d.act[self._spool_adr[i]] = min(max(position, 0.0), vmax)
            d.act[self._spool_rate_adr[i]] = rate
            # the Dahl hysteresis state: on its virgin curve unless given
            d.act[self._hyst_adr[i]] = (
                0.0 if hysteresis is None else min(max(float(hysteresis[i]), -1.0), 1.0)
            )
        d.ctrl[:] = closed
        mujoco.mj_forward(m, d)
        err = self.chain_error()
        if err > 1e-9:
            raise TwinError(f"t = {self.time:.4f} s: chain not closed after reset ({err:.3g} m)")

    def _check_position(self, z: float) -> None:
        stop = self.params.mechanics.end_stop
        if not (math.isfinite(z) and abs(z) < stop):
            raise InputError(f"carriage position z = {z!r} m must lie inside the end stops (+-{stop} m)")

    # ------------------------------------------------------------------ stepping
    def step(self, voltages: Sequence[float]) -> None:
        """Advance one control period with the valve voltages (left, right) held, V.

        Voltages are clipped to the valve's 0..max range (the valve's input saturates).

        Parameters
        ----------
        voltages : tuple of float
            Valve voltages (left, right), V.

        Raises
        ------
        TwinError
            If the state becomes non-finite, the chain comes apart or the carriage passes an end stop, or the
            actuator callbacks are not installed (MuJoCo would run the muscles with zero force).
        InputError
            If a voltage is not finite (a ``ValueError``).
        """
        if not callbacks.is_installed():
            raise TwinError(
                f"t = {self.time:.4f} s: the muscle callbacks are not installed (use 'with twin:' or "
                "pam_axis.twin.actuators.callbacks.install())"
            )
        v_left, v_right = float(voltages[0]), float(voltages[1])
        if not (math.isfinite(v_left) and math.isfinite(v_right)):
            raise InputError(f"valve voltages must be finite, got ({v_left!r}, {v_right!r})")
        vmax = self.params.valve.max_voltage
        v_left = min(max(v_left, 0.0), vmax)
        v_right = min(max(v_right, 0.0), vmax)
        m, d = self.model, self.data
        id_l, id_r = self._act_ids
        self._ctrl[id_l] = v_left
        self._ctrl[id_r] = v_right
        mujoco.mj_step(m, d, self.substeps)
        self._refresh(m, d)
        self._check()

    @staticmethod
    def _refresh(m: mujoco.MjModel, d: mujoco.MjData) -> None:
        """Bring the derived quantities to the state ``mj_step`` arrived at.

        ``mj_step`` leaves them (body and site poses, tendon lengths and velocities, actuator lengths,
        velocities and forces) at the start of its last plant step. These are the stages of
        ``mj_fwdPosition`` that compute them - without the mass matrix, collision and constraint stages,
        which only the next step needs and computes itself - then velocity and actuation; no acceleration
        stage: the state is not advanced. state(), observables(), the chain check and any reader of the data
        (the Rerun scene) see the new state.
        """
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_tendon(m, d)
        mujoco.mj_transmission(m, d)
        mujoco.mj_fwdVelocity(m, d)
        mujoco.mj_fwdActuation(m, d)

    def _check(self) -> None:
        total = (
            sum(self._qpos.tolist()) + sum(self._qvel.tolist()) + sum(self._act.tolist())
        )  # nan/inf propagate
        if not math.isfinite(total):
            raise TwinError(f"t = {self.time:.4f} s: non-finite plant state")
        if any(self._warning_counts.tolist()):
            counts = self._warning_counts.tolist()
            for index, name in _FATAL_WARNING_INDEX:
                if counts[index]:
                    raise TwinError(f"t = {self.time:.4f} s: MuJoCo warning {name} (unstable step)")
        err = self.chain_error()
        if err > CHAIN_LIMIT:
            raise TwinError(
                f"t = {self.time:.4f} s: kinematic chain apart ({err * 1e3:.3g} mm at the head bearing)"
            )
        z = self._qpos.item(self._cart_q)
        stop = self.params.mechanics.end_stop
        if abs(z) >= stop:
            raise TwinError(
                f"t = {self.time:.4f} s: carriage at z = {z:.4f} m, past the end stop (+-{stop} m)"
            )

    # ------------------------------------------------------------------ outputs
    def chain_error(self) -> float:
        """Distance between the head bearing point and the carriage's bearing point, m."""
        bx, by, bz = self._bearing_xpos.tolist()
        cx, cy, cz = self._carriage_xpos.tolist()
        return math.sqrt((bx - cx) ** 2 + (by - cy) ** 2 + (bz - cz) ** 2)

    def sensors(self) -> SensorReading:
        """Read what the controller sees at :attr:`time`: quantised encoder, noisy pressures, offset."""
        q, act = self._qpos, self._act
        return self._sensors.read(
            self.time, q.item(self._cart_q), act.item(self._p_adr[0]), act.item(self._p_adr[1])
        )

    def observables(self) -> tuple[float, float, float, float, float, float, float]:
        """(z, phi, phi_dot, p_left, p_right, force_left, force_right) at :attr:`time`, SI (the truth).

        The same quantities as :meth:`state` (the forces as MuJoCo's actuators apply them at this state), read
        straight from the MuJoCo data: what the closed loop records every sample.
        """
        q, v, act, force = self._qpos, self._qvel, self._act, self.data.actuator_force
        return (
            q.item(self._cart_q),
            q.item(self._hinge_q),
            v.item(self._hinge_v),
            act.item(self._p_adr[0]),
            act.item(self._p_adr[1]),
            -force.item(self._act_ids[0]),
            -force.item(self._act_ids[1]),
        )

    def muscle_forces(self) -> tuple[float, float]:
        """Muscle tensions at the current state, N (as the actuators apply them: hysteresis, clipping)."""
        d = self.data
        fmax = self.params.muscle.max_force
        out = []
        for p_adr, z_adr, ten_id in zip(self._p_adr, self._hyst_adr, self._ten_ids, strict=True):
            dl = self.params.muscle.length - d.ten_length.item(ten_id)
            rate = -d.ten_velocity.item(ten_id)
            out.append(self.physics.tension(dl, rate, d.act.item(p_adr), fmax, d.act.item(z_adr)))
        return out[0], out[1]

    def hysteresis_states(self) -> tuple[float, float]:
        """Return the Dahl hysteresis states (left, right), in [-1, 1] (0 with the rate hysteresis model)."""
        act = self._act
        return act.item(self._hyst_adr[0]), act.item(self._hyst_adr[1])

    def state(self) -> TrueState:
        """Return the true state at :attr:`time` (for logging and tests; never for the controller)."""
        d = self.data
        lm = self.params.muscle.length
        f_l, f_r = self.muscle_forces()
        return TrueState(
            t=self.time,
            phi=d.qpos.item(self._hinge_q),
            phi_dot=d.qvel.item(self._hinge_v),
            z=d.qpos.item(self._cart_q),
            z_dot=d.qvel.item(self._cart_v),
            p_left=d.act.item(self._p_adr[0]),
            p_right=d.act.item(self._p_adr[1]),
            force_left=f_l,
            force_right=f_r,
            contraction_left=lm - d.ten_length.item(self._ten_ids[0]),
            contraction_right=lm - d.ten_length.item(self._ten_ids[1]),
            spool_left=d.act.item(self._spool_adr[0]),
            spool_right=d.act.item(self._spool_adr[1]),
        )

    def physics_state(self) -> np.ndarray:
        """Return the full physical state (:data:`STATE_SPEC`: time, joints, spools, hysteresis, pressure)."""
        out = np.empty(mujoco.mj_stateSize(self.model, STATE_SPEC))
        mujoco.mj_getState(self.model, self.data, out, STATE_SPEC)
        return out

    def set_physics_state(self, state: np.ndarray) -> None:
        """Continue from a state of :meth:`physics_state` (or of :func:`pam_axis.twin.rollout.rollout`).

        Parameters
        ----------
        state : numpy.ndarray
            A state of :meth:`physics_state`.
        """
        state = np.asarray(state, dtype=float)
        if state.shape != (mujoco.mj_stateSize(self.model, STATE_SPEC),) or not np.isfinite(state).all():
            raise InputError(
                f"a twin state is a finite vector of {mujoco.mj_stateSize(self.model, STATE_SPEC)}"
            )
        mujoco.mj_setState(self.model, self.data, state, STATE_SPEC)
        mujoco.mj_forward(self.model, self.data)

    # ------------------------------------------------------------------ scenario events
    def set_carriage_mass(self, mass: float) -> None:
        """Change the carriage mass now (a payload step), kg; the state is kept and ``params`` follows.

        Parameters
        ----------
        mass : float
            The new carriage mass, kg.
        """
        params = self.params.with_carriage_mass(float(mass))  # validates the mass
        m, d = self.model, self.data
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        state = np.empty(mujoco.mj_stateSize(m, spec))
        mujoco.mj_getState(m, d, state, spec)
        m.body_mass[self._carriage_body], m.body_mass[self._slider_body] = split_carriage_mass(mass)
        mujoco.mj_setConst(m, d)
        mujoco.mj_setState(m, d, state, spec)
        mujoco.mj_forward(m, d)
        self.params = params

    def set_supply_pressure(self, pressure: float) -> None:
        """Change the supply pressure now, Pa (absolute): within the supply range and above the exhaust.

        ``params`` follows (mass and supply changes are reflected there, so it describes the plant now).

        Parameters
        ----------
        pressure : float
            The new supply pressure, Pa (absolute).
        """
        supply = dataclasses.replace(self.params.supply, supply_pressure=float(pressure))  # validates
        self.params = dataclasses.replace(self.params, supply=supply)
        self.physics.supply = supply.supply_pressure

    def set_pressure_sensor_offset(self, offset: float) -> None:
        """Offset added to both pressure readings from now on, Pa.

        Parameters
        ----------
        offset : float
            The offset, Pa.
        """
        self._sensors.set_offset(offset)
