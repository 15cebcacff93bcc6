"""The controller's own control model: eq. (1)-(7) with x = [phi, phi_dot, p_l, p_r], u = [u_l, u_r].

The model is built ONCE from the nominal parameter set (:class:`pam_axis.twin.params.PlantParameters`
defaults: force fit A, 18 kg carriage, nominal geometry) with the valve's sonic conductance assumed 10 % low,
because the controller knows the valve only approximately. It never reads a twin.

States and inputs (SI):

- ``phi`` rocker angle from the plumb line, rad; ``phi_dot`` its rate, rad/s;
- ``p_l``, ``p_r`` ABSOLUTE muscle pressures, Pa;
- ``u_l``, ``u_r`` = R_L T_0 mdot, Pa m^3/s (eq. 6).

The parameters are packed into one float64 vector ``theta`` whose layout is declared once in :data:`LAYOUT`
(a :class:`pam_axis.packed.Layout`); the compiled kernels read it through module-level offset constants taken
from that declaration. The physics formulas come from
:mod:`pam_axis.twin.physics.kinematics`, :mod:`pam_axis.twin.physics.muscle` and
:mod:`pam_axis.twin.physics.valve` (one source for plant and controller); this module only composes them into
the state equation, its explicit-Euler discretisation at t_s and the exact Jacobians A = df_d/dx, B = df_d/du
of the discrete map (eq. 21-22).

Friction. The paper's model has none: the disturbance observer (eq. 30-35) finds it as part of tau_U, and the
nominal model keeps it that way (:data:`NO_FRICTION`). A controller model from a parameter file that gives
``[friction]`` keys (an identified rig, :meth:`NominalModel.from_tables`) adds that known friction to k(phi,
phi_dot) - the carriage's smoothed Coulomb and viscous force through dz/dphi = l (1 + tan^2 phi), the pivot's
smoothed Coulomb torque, the same formulas as the plant's (:func:`pam_axis.twin.physics.friction.coulomb`) -
so that the observer only has to find what the file does not know.
"""

from __future__ import annotations

import dataclasses
import pathlib
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np

import pam_axis.twin.physics.kinematics
import pam_axis.twin.physics.muscle
import pam_axis.twin.physics.valve
from pam_axis import _kernel_cache, packed
from pam_axis.errors import InputError
from pam_axis.packed import Layout
from pam_axis.twin.param_files import apply_tables, read_tables
from pam_axis.twin.params import Friction, PlantParameters, Valve
from pam_axis.twin.physics.kinematics import LEFT, RIGHT, contraction
from pam_axis.twin.physics.muscle import force_coefficients, muscle_force, pressure_rate, volume
from pam_axis.twin.physics.valve import iso6358_flow

#: Modules whose kernels numba caches on disk (``njit(cache=True)``), the shared physics they call and the
#: layout helper their offset constants come from: the cache of every kernel is keyed on all of them
#: (:mod:`pam_axis._kernel_cache`).
_KERNEL_SOURCES = (
    "model.py",
    "controller.py",
    "flatness.py",
    "nmpc.py",
    "observer.py",
    "valve_inverse.py",
    "mass_estimator.py",
    "rti/riccati.py",
    "rti/qp.py",
    "rti/kernel.py",
)
_SHARED_MODULES = (
    pam_axis.twin.physics.kinematics,
    pam_axis.twin.physics.muscle,
    pam_axis.twin.physics.valve,
    packed,
)
_kernel_cache.declare(
    [pathlib.Path(__file__).resolve().parent / name for name in _KERNEL_SOURCES]
    + [pathlib.Path(mod.__file__) for mod in _SHARED_MODULES]
)

#: State and input names, declared once.
STATE_NAMES = ("phi", "phi_dot", "p_left", "p_right")
INPUT_NAMES = ("u_left", "u_right")
N_STATE = len(STATE_NAMES)
N_INPUT = len(INPUT_NAMES)

#: Layout of the packed parameter vector ``theta``.
LAYOUT = Layout(
    (
        ("carriage_mass", 1),
        ("lever_length", 1),
        ("rocker_mass", 1),
        ("rocker_inertia", 1),
        ("rod_mass", 1),
        ("mount_height", 1),
        ("rocker_mount_offset", 1),
        ("frame_mount_offset", 1),
        ("gravity", 1),
        ("muscle_length", 1),
        ("force_a", 4),
        ("force_b", 5),
        ("volume_a", 4),
        ("volume_b0", 1),
        ("volume_b1", 1),
        ("polytropic_exponent", 1),
        ("rt0", 1),
        ("sonic_conductance", 1),
        ("critical_ratio", 1),
        ("reference_density", 1),
        ("reference_temperature", 1),
        ("temperature", 1),
        ("supply_pressure", 1),
        ("exhaust_pressure", 1),
        ("closed_voltage", 1),
        ("max_voltage", 1),
        ("overlap", 1),
        ("leakage", 1),
        ("carriage_coulomb", 1),
        ("carriage_viscous", 1),
        ("carriage_smoothing", 1),
        ("pivot_coulomb", 1),
        ("pivot_smoothing", 1),
    )
)

#: Index of each entry of :data:`LAYOUT` in ``theta``.
OFFSET = LAYOUT.offset
#: Length of ``theta``.
THETA_SIZE = LAYOUT.size
# Module-level integer constants: numba freezes them into the compiled kernels.
MC = OFFSET["carriage_mass"]
LEV = OFFSET["lever_length"]
MR = OFFSET["rocker_mass"]
JR = OFFSET["rocker_inertia"]
MA = OFFSET["rod_mass"]
LA = OFFSET["mount_height"]
BOFF = OFFSET["rocker_mount_offset"]
AOFF = OFFSET["frame_mount_offset"]
GRAV = OFFSET["gravity"]
LM = OFFSET["muscle_length"]
FA = OFFSET["force_a"]
FB = OFFSET["force_b"]
VA = OFFSET["volume_a"]
VB0 = OFFSET["volume_b0"]
VB1 = OFFSET["volume_b1"]
NPOLY = OFFSET["polytropic_exponent"]
RT0 = OFFSET["rt0"]
CMAX = OFFSET["sonic_conductance"]
BCRIT = OFFSET["critical_ratio"]
RHO0 = OFFSET["reference_density"]
TREF = OFFSET["reference_temperature"]
TEMP = OFFSET["temperature"]
PSUP = OFFSET["supply_pressure"]
PEXH = OFFSET["exhaust_pressure"]
FCC = OFFSET["carriage_coulomb"]
FCV = OFFSET["carriage_viscous"]
FCS = OFFSET["carriage_smoothing"]
FPC = OFFSET["pivot_coulomb"]
FPS = OFFSET["pivot_smoothing"]
VCLOSED = OFFSET["closed_voltage"]
VMAX = OFFSET["max_voltage"]
OVERLAP = OFFSET["overlap"]
LEAK = OFFSET["leakage"]

#: The controller's assumption about the valve: sonic conductance 10 % below the nominal value.
NOMINAL_CONDUCTANCE_FACTOR = 0.9
#: The paper's model: no friction (the observer finds it).
NO_FRICTION = Friction(carriage_coulomb=0.0, carriage_viscous=0.0, pivot_coulomb=0.0)


def pack(
    params: PlantParameters,
    conductance_factor: float = NOMINAL_CONDUCTANCE_FACTOR,
    friction: Friction = NO_FRICTION,
) -> np.ndarray:
    """Pack a parameter set into the model's parameter vector ``theta`` (layout :data:`LAYOUT`).

    ``friction`` is the friction the model knows (``params.friction`` is the plant's and is not used).
    """
    m, mu, s, v = params.mechanics, params.muscle, params.supply, params.valve
    fa, fb = force_coefficients(mu)
    values = {
        "carriage_mass": m.carriage_mass,
        "lever_length": m.lever_length,
        "rocker_mass": m.rocker_mass,
        "rocker_inertia": m.rocker_inertia,
        "rod_mass": m.rod_mass,
        "mount_height": m.mount_height,
        "rocker_mount_offset": m.rocker_mount_offset,
        "frame_mount_offset": params.frame_mount_offset,
        "gravity": m.gravity,
        "muscle_length": mu.length,
        "force_a": fa,
        "force_b": fb,
        "volume_a": mu.volume_a,
        "volume_b0": mu.volume_b0,
        "volume_b1": mu.volume_b1,
        "polytropic_exponent": mu.polytropic_exponent,
        "rt0": s.gas_constant * s.temperature,
        "sonic_conductance": v.sonic_conductance * conductance_factor,
        "critical_ratio": v.critical_ratio,
        "reference_density": v.reference_density,
        "reference_temperature": v.reference_temperature,
        "temperature": s.temperature,
        "supply_pressure": s.supply_pressure,
        "exhaust_pressure": s.exhaust_pressure,
        "closed_voltage": v.closed_voltage,
        "max_voltage": v.max_voltage,
        "overlap": v.overlap,
        "leakage": v.leakage,
        "carriage_coulomb": friction.carriage_coulomb,
        "carriage_viscous": friction.carriage_viscous,
        "carriage_smoothing": friction.carriage_smoothing,
        "pivot_coulomb": friction.pivot_coulomb,
        "pivot_smoothing": friction.pivot_smoothing,
    }
    return LAYOUT.pack(values)


@dataclass(frozen=True)
class NominalModel:
    """The controller's model: the parameter set it believes in and its packed vector.

    Attributes
    ----------
    params : PlantParameters
        The parameter set the model was built from (the nominal one for :meth:`nominal`).
    conductance_factor : float
        Assumed valve sonic conductance relative to ``params.valve`` (0.9: 10 % low).
    friction : Friction
        The friction the model knows (:data:`NO_FRICTION` for the paper's model; ``params.friction`` is not
        used).
    theta : numpy.ndarray
        Packed float64 parameter vector for the compiled kernels (layout :data:`LAYOUT`).
    """

    params: PlantParameters
    conductance_factor: float
    friction: Friction
    theta: np.ndarray = dataclasses.field(repr=False, compare=False)

    @classmethod
    def from_parameters(
        cls,
        params: PlantParameters,
        conductance_factor: float = NOMINAL_CONDUCTANCE_FACTOR,
        friction: Friction = NO_FRICTION,
    ) -> NominalModel:
        """Build a control model for an explicit parameter set (and the friction it knows).

        Parameters
        ----------
        params : PlantParameters
            The parameter set the model is built from (its nominal values).
        conductance_factor : float, optional
            The valve conductance assumed, relative to ``params``.
        friction : Friction, optional
            The friction the model knows (default none, as in the paper).
        """
        if not conductance_factor > 0.0:
            raise InputError(f"conductance_factor = {conductance_factor!r} must be > 0")
        theta = pack(params, conductance_factor, friction)
        theta.setflags(write=False)
        return cls(params=params, conductance_factor=conductance_factor, friction=friction, theta=theta)

    @classmethod
    def from_tables(cls, tables: Mapping[str, Mapping[str, Any]], source: str = "") -> NominalModel:
        """Build the controller's model from parameter-file tables (:mod:`pam_axis.twin.param_files`).

        The values the tables give replace the nominal assumptions (force map and its scale, volume, valve
        characteristic - used by the valve inverse too -, polytropic exponent, masses, geometry, friction);
        for the rest the nominal assumptions stay: the valve conductance 10 % low unless the tables give
        ``valve.sonic_conductance`` (then it is taken as it is), and no friction but the ``[friction]`` keys
        the tables give.

        Parameters
        ----------
        tables : Mapping[str, Mapping[str, Any]]
            Table -> key -> value, as a parameter file holds them.
        source : str, optional
            Where the tables come from, for messages.
        """
        params = apply_tables(PlantParameters(), tables, source)
        given = "sonic_conductance" in tables.get("valve", {})
        known = {key: getattr(params.friction, key) for key in tables.get("friction", {})}
        friction = dataclasses.replace(NO_FRICTION, **known)
        return cls.from_parameters(params, 1.0 if given else NOMINAL_CONDUCTANCE_FACTOR, friction)

    @classmethod
    def from_file(cls, path: str | pathlib.Path) -> NominalModel:
        """:meth:`from_tables` of a parameter file (validated).

        Parameters
        ----------
        path : str or pathlib.Path
            The parameter file.
        """
        return cls.from_tables(read_tables(path), str(path))

    @classmethod
    def nominal(cls) -> NominalModel:
        """Build the controller's own model: ``PlantParameters()``, valve conductance assumed 10 % low."""
        return cls.from_parameters(PlantParameters(), NOMINAL_CONDUCTANCE_FACTOR)

    @property
    def valve(self) -> Valve:
        """The valve as the controller believes it (conductance scaled)."""
        v = self.params.valve
        return dataclasses.replace(v, sonic_conductance=v.sonic_conductance * self.conductance_factor)

    # Python-facing conveniences (each a call into the compiled kernels).
    def rhs(self, x: np.ndarray, u: np.ndarray, tau_u: float = 0.0) -> np.ndarray:
        """Continuous state derivative dx/dt of eq. (1) and (6).

        Parameters
        ----------
        x : numpy.ndarray
            State [phi, phi_dot, p_l, p_r].
        u : numpy.ndarray
            Input [u_l, u_r] = R_L T_0 mdot, Pa m^3/s.
        tau_u : float, optional
            Disturbance torque tau_U, N m.
        """
        return rhs(self.theta, np.asarray(x, float), np.asarray(u, float), float(tau_u))

    def step(self, x: np.ndarray, u: np.ndarray, tau_u: float, ts: float) -> np.ndarray:
        """One explicit-Euler step x + t_s f(x, u).

        Parameters
        ----------
        x : numpy.ndarray
            State [phi, phi_dot, p_l, p_r].
        u : numpy.ndarray
            Input [u_l, u_r] = R_L T_0 mdot, Pa m^3/s.
        tau_u : float
            Disturbance torque tau_U, N m.
        ts : float
            Step, s.
        """
        out = np.empty(N_STATE)
        euler_step(self.theta, np.asarray(x, float), np.asarray(u, float), float(tau_u), float(ts), out)
        return out

    def jacobians(
        self, x: np.ndarray, u: np.ndarray, tau_u: float, ts: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Exact Jacobians (A, B) of the explicit-Euler map at (x, u), eq. (21)-(22).

        Parameters
        ----------
        x : numpy.ndarray
            State [phi, phi_dot, p_l, p_r].
        u : numpy.ndarray
            Input [u_l, u_r] = R_L T_0 mdot, Pa m^3/s.
        tau_u : float
            Disturbance torque tau_U, N m.
        ts : float
            Step, s.
        """
        a = np.empty((N_STATE, N_STATE))
        b = np.empty((N_STATE, N_INPUT))
        out = np.empty(N_STATE)
        euler_step_jac(
            self.theta, np.asarray(x, float), np.asarray(u, float), float(tau_u), float(ts), out, a, b
        )
        return a, b

    def input_bounds(self, p: float) -> tuple[float, float]:
        """(u_min, u_max) the nominal valve delivers at pressure p (vent / fill fully open), Pa m^3/s.

        Parameters
        ----------
        p : float
            Absolute muscle pressure, Pa.
        """
        return input_bounds(self.theta, float(p))


# ----------------------------------------------------------------------------------------------------
# Compiled kernels
# ----------------------------------------------------------------------------------------------------
#
# The per-point terms below are inlined into their callers (``inline="always"``), and the whole evaluation of
# one stage - :func:`rhs_terms` (the step) and :func:`stage_jacobian` (the step and its Jacobians) - is one
# compiled call: the NMPC evaluates the model 150 to 300 times a sample, and a call per term (with the array
# views it passed on) cost more than their arithmetic. Inlining changes no operation and no order of
# operations: the results are the same bits. Each inlined copy costs compile time; one call per stage costs
# about as much as inlining the stage too. The coefficient vectors are read into tuples (no array view per
# call); their lengths are those of LAYOUT.

if LAYOUT.length["force_a"] != 4 or LAYOUT.length["force_b"] != 5 or LAYOUT.length["volume_a"] != 4:
    raise RuntimeError("the compiled kernels read force_a, force_b, volume_a as 4, 5, 4 coefficients")


@numba.njit(cache=True, inline="always")
def force_map(
    th: np.ndarray,
) -> tuple[tuple[float, float, float, float], tuple[float, float, float, float, float]]:
    """Read the force map's coefficients (a_0..a_3, b_0..b_4) of eq. (7) into tuples."""
    fa = (th[FA], th[FA + 1], th[FA + 2], th[FA + 3])
    fb = (th[FB], th[FB + 1], th[FB + 2], th[FB + 3], th[FB + 4])
    return fa, fb


@numba.njit(cache=True, inline="always")
def volume_map(th: np.ndarray) -> tuple[float, float, float, float]:
    """Read the volume polynomial's coefficients a_0..a_3 of eq. (5) into a tuple."""
    return (th[VA], th[VA + 1], th[VA + 2], th[VA + 3])


@numba.njit(cache=True, inline="always")
def mechanics_terms(th: np.ndarray, phi: float, w: float) -> tuple[float, float, float, float, float]:
    """J(phi), dJ/dphi, k(phi, phi_dot), dk/dphi, dk/dphi_dot of eq. (1).

    J = m_C l^2 (1 + tan^2 phi)^2 + J_R + m_A l_A^2,
    k = 2 m_C l^2 (1 + tan^2 phi)^2 tan(phi) phi_dot^2 - (m_R / 2 l + m_A l_A) g sin(phi) + k_F,

    with the friction the model knows (zero for the paper's model, see the module docstring):
    k_F = (F_C tanh(z_dot / v_C) + c z_dot) dz/dphi + T_P tanh(phi_dot / w_P), z_dot = dz/dphi phi_dot.
    """
    t = np.tan(phi)
    s = 1.0 + t * t
    ml2 = th[MC] * th[LEV] * th[LEV]
    grav = (0.5 * th[MR] * th[LEV] + th[MA] * th[LA]) * th[GRAV]
    jj = ml2 * s * s + th[JR] + th[MA] * th[LA] * th[LA]
    djj = 4.0 * ml2 * t * s * s
    k = 2.0 * ml2 * s * s * t * w * w - grav * np.sin(phi)
    dk_dphi = 2.0 * ml2 * w * w * (4.0 * t * t * s * s + s * s * s) - grav * np.cos(phi)
    dk_dw = 4.0 * ml2 * s * s * t * w
    # carriage friction through dz/dphi = l s (d/dphi: 2 l t s), pivot friction directly
    zp = th[LEV] * s
    zpp = 2.0 * th[LEV] * t * s
    zd = zp * w
    g = th[FCV] * zd
    dg = th[FCV]
    if th[FCC] != 0.0:
        h = np.tanh(zd / th[FCS])
        g += th[FCC] * h
        dg += th[FCC] * (1.0 - h * h) / th[FCS]
    k += g * zp
    dk_dphi += dg * zpp * w * zp + g * zpp
    dk_dw += dg * zp * zp
    if th[FPC] != 0.0:
        h = np.tanh(w / th[FPS])
        k += th[FPC] * h
        dk_dw += th[FPC] * (1.0 - h * h) / th[FPS]
    return jj, djj, k, dk_dphi, dk_dw


@numba.njit(cache=True, inline="always")
def muscle_geometry(th: np.ndarray, phi: float, side: float) -> tuple[float, float, float]:
    """Contraction dl(phi) of one muscle (eq. 3-4) and its first two derivatives with respect to phi."""
    return contraction(phi, th[LM], th[LA], th[AOFF], th[BOFF], side)


@numba.njit(cache=True, inline="always")
def torque_terms(
    th: np.ndarray,
    dll: float,
    dll1: float,
    dll2: float,
    dlr: float,
    dlr1: float,
    dlr2: float,
    pl: float,
    pr: float,
) -> tuple[float, float, float, float]:
    """:func:`drive_torque` from the contractions and their phi-derivatives (computed once by the caller)."""
    fa, fb = force_map(th)
    fl, fl_dl, fl_p = muscle_force(fa, fb, dll, pl)
    fr, fr_dl, fr_p = muscle_force(fa, fb, dlr, pr)
    tau = fl * dll1 + fr * dlr1
    dtau = fl_dl * dll1 * dll1 + fl * dll2 + fr_dl * dlr1 * dlr1 + fr * dlr2
    return tau, dtau, fl_p * dll1, fr_p * dlr1


@numba.njit(cache=True, inline="always")
def drive_torque(th: np.ndarray, phi: float, pl: float, pr: float) -> tuple[float, float, float, float]:
    """Drive torque tau (eq. 2 by virtual work: sum F_i d(dl_i)/dphi) and dtau/dphi, dtau/dp_l, dtau/dp_r."""
    dll, dll1, dll2 = muscle_geometry(th, phi, LEFT)
    dlr, dlr1, dlr2 = muscle_geometry(th, phi, RIGHT)
    return torque_terms(th, dll, dll1, dll2, dlr, dlr1, dlr2, pl, pr)


@numba.njit(cache=True, inline="always")
def pressure_terms(
    th: np.ndarray, dl: float, dl1: float, dl2: float, w: float, p: float, u: float
) -> tuple[float, float, float, float, float]:
    """dp/dt of eq. (6) for one muscle and its partials with respect to phi, phi_dot, p and u.

    With D = V + n p dV/dp and N = u - dV/ddl p d(dl)/dt, dp/dt = n N / D. Eq. (5) is affine in p, so
    d2V/dp2 = 0.
    """
    n = th[NPOLY]
    va = volume_map(th)
    v, vp, vl, vll, vlp = volume(va, th[VB0], th[VB1], dl, p)
    pdot = pressure_rate(va, th[VB0], th[VB1], n, dl, dl1 * w, p, u)
    d = v + n * p * vp
    dd_dp = vp + n * vp
    dd_ddl = vl + n * p * vlp
    dn_dp = -(vlp * p + vl) * dl1 * w
    dn_dphi = -p * w * (vll * dl1 * dl1 + vl * dl2)
    dn_dw = -vl * p * dl1
    inv = n / d
    d_dp = inv * dn_dp - pdot * dd_dp / d
    d_dphi = inv * dn_dphi - pdot * dd_ddl * dl1 / d
    return pdot, d_dphi, inv * dn_dw, d_dp, inv


@numba.njit(cache=True)
def rhs_terms(th: np.ndarray, phi: float, w: float, pl: float, pr: float, ul: float, ur: float, tau_u: float):
    """Continuous f(x, u) of eq. (1) and (6) as a tuple (no allocation): J phi_dd + k = tau - tau_U."""
    jj, _, k, _, _ = mechanics_terms(th, phi, w)
    dll, dll1, dll2 = muscle_geometry(th, phi, LEFT)
    dlr, dlr1, dlr2 = muscle_geometry(th, phi, RIGHT)
    tau, _, _, _ = torque_terms(th, dll, dll1, dll2, dlr, dlr1, dlr2, pl, pr)
    va = volume_map(th)
    dpl = pressure_rate(va, th[VB0], th[VB1], th[NPOLY], dll, dll1 * w, pl, ul)
    dpr = pressure_rate(va, th[VB0], th[VB1], th[NPOLY], dlr, dlr1 * w, pr, ur)
    return w, (tau - tau_u - k) / jj, dpl, dpr


@numba.njit(cache=True)
def rhs(th: np.ndarray, x: np.ndarray, u: np.ndarray, tau_u: float) -> np.ndarray:
    """Continuous dx/dt = f(x, u) of eq. (1) and (6) as an array."""
    out = np.empty(4)
    out[0], out[1], out[2], out[3] = rhs_terms(th, x[0], x[1], x[2], x[3], u[0], u[1], tau_u)
    return out


@numba.njit(cache=True, inline="always")
def euler_step(
    th: np.ndarray, x: np.ndarray, u: np.ndarray, tau_u: float, ts: float, out: np.ndarray
) -> None:
    """Advance one explicit Euler step, out = x + t_s f(x, u) (eq. 8); ``out`` may alias ``x``."""
    f0, f1, f2, f3 = rhs_terms(th, x[0], x[1], x[2], x[3], u[0], u[1], tau_u)
    out[0] = x[0] + ts * f0
    out[1] = x[1] + ts * f1
    out[2] = x[2] + ts * f2
    out[3] = x[3] + ts * f3


@numba.njit(cache=True)
def stage_jacobian(
    th: np.ndarray, phi: float, w: float, pl: float, pr: float, ul: float, ur: float, tau_u: float, ts: float
) -> tuple[float, ...]:
    """Euler step and the entries of its exact Jacobians A = I + t_s df/dx, B = t_s df/du that are not fixed.

    Returns
    -------
    tuple
        (x_next[0..3], A_10, A_11, A_12, A_13, A_20, A_21, A_22, A_30, A_31, A_33, B_20, B_31). The other
        entries are fixed by the structure of eq. (1) and (6): A row 0 = [1, t_s, 0, 0], A_23 = A_32 = 0, and
        B = 0 but B_20, B_31 (each valve feeds its own muscle).
    """
    jj, djj, k, dk_dphi, dk_dw = mechanics_terms(th, phi, w)
    dll, dll1, dll2 = muscle_geometry(th, phi, LEFT)
    dlr, dlr1, dlr2 = muscle_geometry(th, phi, RIGHT)
    tau, dtau, dtau_l, dtau_r = torque_terms(th, dll, dll1, dll2, dlr, dlr1, dlr2, pl, pr)
    acc = (tau - tau_u - k) / jj
    fl, fl_phi, fl_w, fl_p, fl_u = pressure_terms(th, dll, dll1, dll2, w, pl, ul)
    fr, fr_phi, fr_w, fr_p, fr_u = pressure_terms(th, dlr, dlr1, dlr2, w, pr, ur)
    return (
        phi + ts * w,
        w + ts * acc,
        pl + ts * fl,
        pr + ts * fr,
        0.0 + ts * ((dtau - dk_dphi) / jj - acc * djj / jj),
        1.0 + -ts * dk_dw / jj,
        ts * dtau_l / jj,
        ts * dtau_r / jj,
        ts * fl_phi,
        ts * fl_w,
        1.0 + ts * fl_p,
        ts * fr_phi,
        ts * fr_w,
        1.0 + ts * fr_p,
        ts * fl_u,
        ts * fr_u,
    )


@numba.njit(cache=True)
def euler_step_jac(
    th: np.ndarray,
    x: np.ndarray,
    u: np.ndarray,
    tau_u: float,
    ts: float,
    out: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
) -> None:
    """Euler step into ``out``; exact Jacobians A = I + t_s df/dx into ``a``, B = t_s df/du into ``b``.

    ``out`` may alias ``x`` (the step is computed before anything is written).
    """
    r = stage_jacobian(th, x[0], x[1], x[2], x[3], u[0], u[1], tau_u, ts)
    out[0], out[1], out[2], out[3] = r[0], r[1], r[2], r[3]
    for i in range(4):
        for j in range(4):
            a[i, j] = 0.0
        a[i, i] = 1.0
        b[i, 0] = 0.0
        b[i, 1] = 0.0
    a[0, 1] = ts
    a[1, 0], a[1, 1], a[1, 2], a[1, 3] = r[4], r[5], r[6], r[7]
    a[2, 0], a[2, 1], a[2, 2] = r[8], r[9], r[10]
    a[3, 0], a[3, 1], a[3, 3] = r[11], r[12], r[13]
    b[2, 0], b[3, 1] = r[14], r[15]


@numba.njit(cache=True, inline="always")
def unit_flows(th: np.ndarray, p: float) -> tuple[float, float]:
    """(F(p), E(p)): u = R_L T_0 mdot into a muscle at pressure p per unit conductance of the nominal valve.

    F through the supply port alone (filling), E through the exhaust port alone (venting, counted positive
    out of the muscle). The valve's flow is linear in each port's conductance: u = C_fill F - C_vent E.
    """
    b, rho0, t_ref, temp = th[BCRIT], th[RHO0], th[TREF], th[TEMP]
    fill = iso6358_flow(1.0, b, rho0, t_ref, th[PSUP], p, temp)
    vent = iso6358_flow(1.0, b, rho0, t_ref, p, th[PEXH], temp)
    return th[RT0] * fill, th[RT0] * vent


@numba.njit(cache=True, inline="always")
def input_bounds(th: np.ndarray, p: float) -> tuple[float, float]:
    """(u_min, u_max) of the nominal valve at pressure p: fully venting / filling (other port leaking)."""
    cmax = th[CMAX]
    leak = cmax * th[LEAK]
    fill, vent = unit_flows(th, p)
    return leak * fill - cmax * vent, cmax * fill - leak * vent


@numba.njit(cache=True)
def model_acceleration(th: np.ndarray, phi: float, w: float, pl: float, pr: float, tau_u: float) -> float:
    """phi_dd of eq. (1) at the given state: (tau(phi, p) - tau_U - k(phi, phi_dot)) / J(phi), rad/s^2."""
    jj, _, k, _, _ = mechanics_terms(th, phi, w)
    tau, _, _, _ = drive_torque(th, phi, pl, pr)
    return (tau - tau_u - k) / jj
