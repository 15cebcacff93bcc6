"""Reference trajectories of the flat outputs: carriage position z_C and mean pressure p_M (paper, sec. V).

The paper's trajectory planning module "provides synchronous time optimal trajectories" for the carriage
position and the mean muscle pressure. :meth:`Reference.plan` builds them with ``ruckig``: each move between
two waypoints is one rest-to-rest, time-optimal, jerk-limited trajectory of the two degrees of freedom
(z, p_M), time-synchronised so that both start and end together. :meth:`Reference.sine` builds a smooth
sinusoid that starts and ends at rest.

Both are stored as exact piecewise functions, so the reference and its derivatives are available at any time
without numerical differentiation: a ruckig profile has piecewise-constant jerk, and each of its phases is
kept as the cubic ``p0 + v0 dt + a0 dt^2 / 2 + j dt^3 / 6``. The jerk is right-continuous at phase
boundaries (the value of the phase that starts there). The flat output of the control model,
y1 = phi = atan(z / l) (:func:`pam_axis.twin.physics.kinematics.rocker_angle`), and its derivatives up to the
third follow by the chain rule (:func:`rocker_angle_derivatives`).

Before t = 0 and after ``Reference.duration`` the reference holds its end points at rest.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import ruckig

from pam_axis.errors import InputError
from pam_axis.twin.params import BAR, Mechanics, Supply
from pam_axis.twin.physics.kinematics import rocker_angle
from pam_axis.validation import Bounds, check_number

_MECHANICS = Mechanics()
_SUPPLY = Supply()

#: Accepted range of the mean pressure, absolute, Pa: exhaust (1 bar) to supply (7 bar) of the nominal rig.
MIN_MEAN_PRESSURE = _SUPPLY.exhaust_pressure
MAX_MEAN_PRESSURE = _SUPPLY.supply_pressure

#: Default limits of the mean-pressure degree of freedom: rate Pa/s, its derivative Pa/s^2 and jerk Pa/s^3
#: (2 bar/s, 20 bar/s^2, 200 bar/s^3). A 1 bar change then takes about 0.6 s. A change of p_M at constant z
#: needs about 0.4 g/s per muscle and bar/s, small beside the 22.8 g/s a valve delivers, so these limits leave
#: the valve capacity to the motion when both degrees of freedom move together.
DEFAULT_PRESSURE_RATE_LIMITS = (2.0 * BAR, 20.0 * BAR, 200.0 * BAR)

#: Names of the reference quantities, in the order of :class:`RefPoint`.
FIELDS = (
    "z",
    "z_dot",
    "z_ddot",
    "z_dddot",
    "p_mean",
    "p_mean_dot",
    "phi",
    "phi_dot",
    "phi_ddot",
    "phi_dddot",
)


@dataclass(frozen=True, slots=True)
class RefPoint:
    """The reference at one instant (SI: m, m/s, m/s^2, m/s^3, Pa, Pa/s, rad, rad/s, rad/s^2, rad/s^3)."""

    z: float
    z_dot: float
    z_ddot: float
    z_dddot: float
    p_mean: float
    p_mean_dot: float
    phi: float
    phi_dot: float
    phi_ddot: float
    phi_dddot: float


@dataclass(frozen=True, slots=True)
class Segment:
    """One motion of the reference: both flat outputs move from (z_start, p_start) to (z_end, p_end)."""

    t_start: float
    t_end: float
    z_start: float
    z_end: float
    p_start: float
    p_end: float


class _Piecewise:
    """Piecewise cubic with constant jerk per piece; the last piece extends to +inf.

    ``knots[i]`` is the start time of piece i, with position, velocity and acceleration
    ``pos[i], vel[i], acc[i]`` there and constant jerk ``jerk[i]``. Before ``knots[0]`` the start value is
    held at rest.
    """

    def __init__(
        self,
        knots: Sequence[float],
        pos: Sequence[float],
        vel: Sequence[float],
        acc: Sequence[float],
        jerk: Sequence[float],
    ) -> None:
        self.knots = np.asarray(knots, dtype=float)
        self.pos = np.asarray(pos, dtype=float)
        self.vel = np.asarray(vel, dtype=float)
        self.acc = np.asarray(acc, dtype=float)
        self.jerk = np.asarray(jerk, dtype=float)
        if np.any(np.diff(self.knots) < 0.0):
            raise RuntimeError("internal error: trajectory knots are not ordered")
        self._rows = list(zip(*(x.tolist() for x in (self.pos, self.vel, self.acc, self.jerk)), strict=True))
        self._knot_list = self.knots.tolist()
        self.breakpoints = np.unique(self.knots)

    def evaluate_scalar(self, t: float) -> tuple[float, float, float, float]:
        """:meth:`evaluate` for one time, in plain floats (a few microseconds)."""
        i = bisect.bisect_right(self._knot_list, t) - 1
        if i < 0:
            return self._rows[0][0], 0.0, 0.0, 0.0
        p0, v0, a0, j = self._rows[i]
        dt = t - self._knot_list[i]
        p = p0 + dt * (v0 + dt * (0.5 * a0 + j * dt / 6.0))
        return p, v0 + dt * (a0 + 0.5 * j * dt), a0 + j * dt, j

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Position and its first three derivatives at the times ``t``."""
        idx = np.searchsorted(self.knots, t, side="right") - 1
        before = idx < 0
        idx = np.maximum(idx, 0)
        dt = np.where(before, 0.0, t - self.knots[idx])
        p0, v0, a0 = self.pos[idx], self.vel[idx], self.acc[idx]
        j = np.where(before, 0.0, self.jerk[idx])
        a = a0 + j * dt
        v = v0 + dt * (a0 + 0.5 * j * dt)
        p = p0 + dt * (v0 + dt * (0.5 * a0 + j * dt / 6.0))
        return p, v, a, j


class _Sinusoid:
    """z(t) = c + A e(t) sin(w (t - t0)) on [t0, t0 + T] with a C3 amplitude window e, rest outside."""

    # smoothstep of order 7: S(0) = 0, S(1) = 1, S', S'', S''' vanish at both ends
    _S = np.polynomial.Polynomial([0.0, 0.0, 0.0, 0.0, 35.0, -84.0, 70.0, -20.0])

    def __init__(
        self, center: float, amplitude: float, period: float, t0: float, length: float, ramp: float
    ) -> None:
        self.center, self.amplitude, self.t0, self.length, self.ramp = center, amplitude, t0, length, ramp
        self.omega = 2.0 * math.pi / period
        self._dS = [self._S.deriv(k) if k else self._S for k in range(4)]
        self.breakpoints = np.unique([t0, t0 + min(ramp, length), t0 + max(length - ramp, 0.0), t0 + length])

    def _step(self, x: np.ndarray, sign: float) -> list[np.ndarray]:
        """S(x) and its derivatives with respect to time, for x = +-(time) / ramp, clipped to [0, 1]."""
        inside = (x > 0.0) & (x < 1.0)
        xc = np.clip(x, 0.0, 1.0)
        out = [self._dS[0](xc)]
        for k in range(1, 4):
            out.append(np.where(inside, self._dS[k](xc) * (sign / self.ramp) ** k, 0.0))
        return out

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        tau = np.clip(t - self.t0, 0.0, self.length)
        rise = self._step(tau / self.ramp, 1.0)
        fall = self._step((self.length - tau) / self.ramp, -1.0)
        binom = ((1,), (1, 1), (1, 2, 1), (1, 3, 3, 1))
        env = [sum(c * rise[i] * fall[k - i] for i, c in enumerate(binom[k])) for k in range(4)]
        w, arg = self.omega, self.omega * tau
        s, c = np.sin(arg), np.cos(arg)
        trig = [s, w * c, -w * w * s, -(w**3) * c]
        out = [sum(cf * env[i] * trig[k - i] for i, cf in enumerate(binom[k])) for k in range(4)]
        return (
            self.center + self.amplitude * out[0],
            self.amplitude * out[1],
            self.amplitude * out[2],
            self.amplitude * out[3],
        )


def rocker_angle_derivatives(
    z: np.ndarray, z_dot: np.ndarray, z_ddot: np.ndarray, z_dddot: np.ndarray, lever_length: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Compute phi = atan(z / l) and its first three time derivatives by the chain rule.

    With u = z / l and g = 1 / (1 + u^2):
    phi' = g u',  phi'' = g u'' - 2 g^2 u u'^2,
    phi''' = g u''' - 6 g^2 u u' u'' - 2 g^2 u'^3 + 8 g^3 u^2 u'^3.
    """
    u, u1, u2, u3 = (np.asarray(x, dtype=float) / lever_length for x in (z, z_dot, z_ddot, z_dddot))
    g = 1.0 / (1.0 + u * u)
    g2 = g * g
    phi = np.arctan(u)
    phi1 = g * u1
    phi2 = g * u2 - 2.0 * g2 * u * u1 * u1
    phi3 = g * u3 - 6.0 * g2 * u * u1 * u2 - 2.0 * g2 * u1**3 + 8.0 * g2 * g * u * u * u1**3
    return phi, phi1, phi2, phi3


def _rocker_angle_derivatives_scalar(
    z: float, z1: float, z2: float, z3: float, lever_length: float
) -> tuple[float, float, float, float]:
    """:func:`rocker_angle_derivatives` for plain floats (same formulas)."""
    u, u1, u2, u3 = z / lever_length, z1 / lever_length, z2 / lever_length, z3 / lever_length
    g = 1.0 / (1.0 + u * u)
    g2 = g * g
    return (
        rocker_angle(z, lever_length),
        g * u1,
        g * u2 - 2.0 * g2 * u * u1 * u1,
        g * u3 - 6.0 * g2 * u * u1 * u2 - 2.0 * g2 * u1**3 + 8.0 * g2 * g * u * u * u1**3,
    )


# ----------------------------------------------------------------------------------------------- validation
#: Relative reductions of the (velocity, acceleration, jerk) limits tried, in order, when ruckig fails on a
#: feasible rest-to-rest move. Its step 1 can miss a profile whose limits meet exactly at a phase boundary
#: (the time to the acceleration limit, the velocity gained on the way and the distance coincide, e.g.
#: v = a^2 / j and d = 2 a^3 / j^2): about one such move in eight failed before. A limit lowered by 1e-9 of
#: itself moves the boundary off the degenerate case and changes nothing measurable.
LIMIT_NUDGES = (
    (0.0, 0.0, 0.0),
    (1e-9, 0.0, 0.0),
    (0.0, 1e-9, 0.0),
    (0.0, 0.0, 1e-9),
    (1e-9, 1e-9, 1e-9),
    (1e-8, 2e-8, 3e-8),
    (1e-7, 0.0, 2e-7),
)


_RUCKIG_ERRORS = (RuntimeError, *((ruckig.RuckigError,) if hasattr(ruckig, "RuckigError") else ()))


class PlanningError(InputError):
    """A move the planner cannot make; the message is one line naming the move."""


def _plan_move(
    otg: ruckig.Ruckig,
    start: Sequence[float],
    target: Sequence[float],
    max_velocity: Sequence[float],
    max_acceleration: Sequence[float],
    max_jerk: Sequence[float],
    *,
    move: str,
) -> ruckig.Trajectory:
    """One time-synchronised rest-to-rest ruckig trajectory, retried with :data:`LIMIT_NUDGES` on a failure.

    Parameters
    ----------
    otg : ruckig.Ruckig
        The planner (its degrees of freedom match the sequences).
    start, target : Sequence[float]
        Positions at the start and the end of the move, per degree of freedom.
    max_velocity, max_acceleration, max_jerk : Sequence[float]
        Limits per degree of freedom (never exceeded: the nudges only lower them).
    move : str
        The move as a user reads it, for the error message.

    Returns
    -------
    ruckig.Trajectory
        The planned trajectory.

    Raises
    ------
    PlanningError
        If no nudge gives a trajectory.
    """
    dofs = len(start)
    last = "no attempt"
    for dv, da, dj in LIMIT_NUDGES:
        inp = ruckig.InputParameter(dofs)  # velocities and accelerations default to zero: rest to rest
        inp.current_position = list(start)
        inp.target_position = list(target)
        inp.max_velocity = [v * (1.0 - dv) for v in max_velocity]
        inp.max_acceleration = [a * (1.0 - da) for a in max_acceleration]
        inp.max_jerk = [j * (1.0 - dj) for j in max_jerk]
        inp.synchronization = ruckig.Synchronization.Time
        traj = ruckig.Trajectory(dofs)
        try:
            result = otg.calculate(inp, traj)
        except _RUCKIG_ERRORS as exc:  # ruckig's error carries its input dump: keep the first line
            last = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            continue
        if result in (ruckig.Result.Working, ruckig.Result.Finished):
            return traj
        last = str(result)
    raise PlanningError(f"the trajectory planner could not plan the move {move} ({last})")


def _positive(name: str, value: object, unit: str) -> float:
    return check_number(name, value, Bounds(0.0, lo_open=True, unit=unit), show_unit=True)


def _non_negative(name: str, value: object, unit: str) -> float:
    return check_number(name, value, Bounds(0.0, unit=unit), show_unit=True)


def _position(name: str, value: object, workspace: float) -> float:
    bounds = Bounds(-workspace, workspace, unit="m")
    return check_number(name, value, bounds, show_unit=True, outside="outside the workspace")


#: The accepted mean pressures: exhaust to supply, absolute.
_MEAN_PRESSURE = Bounds(
    MIN_MEAN_PRESSURE,
    MAX_MEAN_PRESSURE,
    unit="Pa",
    note=f"{MIN_MEAN_PRESSURE / BAR:g}..{MAX_MEAN_PRESSURE / BAR:g} bar absolute",
)


def _pressure(name: str, value: object) -> float:
    return check_number(name, value, _MEAN_PRESSURE, show_unit=True)


def _sequence(name: str, value: object) -> list[object]:
    if isinstance(value, str | bytes) or not isinstance(value, Sequence | np.ndarray):
        raise InputError(f"{name} must be a non-empty sequence, got {value!r}")
    items = list(np.asarray(value).ravel()) if isinstance(value, np.ndarray) else list(value)
    if not items:
        raise InputError(f"{name} must be a non-empty sequence, got an empty one")
    return items


# ------------------------------------------------------------------------------------------------ reference
class Reference:
    """Desired flat outputs z_C(t), p_M(t) with their derivatives, and phi(t) = atan(z_C / l) with its.

    Build one with :meth:`plan` (waypoints, synchronous time-optimal jerk-limited moves) or :meth:`sine`.

    Parameters
    ----------
    z_curve, p_curve
        The planned curves of z_C and p_M (made by :meth:`plan` or :meth:`sine`).
    duration, segments, lever_length, workspace
        As under Attributes.

    Attributes
    ----------
    duration : float
        End of the last motion plus the final dwell, s. The reference is at rest after it (and before 0).
    segments : tuple[Segment, ...]
        The motions, in time order.
    lever_length, workspace : float
        l (m) of phi = atan(z / l), and the half-width of the accepted z range (m).
    breakpoints : numpy.ndarray
        Sorted times (s) where a derivative of the reference may jump: the phase boundaries of the jerk of
        either degree of freedom. Inside two consecutive breakpoints every quantity is smooth.
    """

    def __init__(
        self,
        z_curve: _Piecewise | _Sinusoid,
        p_curve: _Piecewise,
        duration: float,
        segments: Sequence[Segment],
        lever_length: float,
        workspace: float,
    ) -> None:
        self._z = z_curve
        self._p = p_curve
        self.duration = float(duration)
        self.segments = tuple(segments)
        self.lever_length = float(lever_length)
        self.workspace = float(workspace)
        self.breakpoints = np.unique(np.concatenate([self._z.breakpoints, self._p.breakpoints]))
        self.breakpoints.setflags(write=False)

    # ------------------------------------------------------------------------------------------- evaluation
    def sample(self, t: np.ndarray | Sequence[float] | float) -> dict[str, np.ndarray]:
        """Sample the reference at the times ``t`` (s): a dict of arrays with the :class:`RefPoint` fields.

        Vectorised: evaluate a whole control grid (plus horizon padding) at once. Times before 0 and after
        ``duration`` give the end points at rest.

        Parameters
        ----------
        t : array_like or float
            Times, s.
        """
        tt = np.asarray(t, dtype=float)
        if not np.all(np.isfinite(tt)):
            raise InputError("sample times t must be finite")
        z, z1, z2, z3 = self._z.evaluate(tt)
        p, p1, _, _ = self._p.evaluate(tt)
        phi, phi1, phi2, phi3 = rocker_angle_derivatives(z, z1, z2, z3, self.lever_length)
        values = (z, z1, z2, z3, p, p1, phi, phi1, phi2, phi3)
        return dict(zip(FIELDS, values, strict=True))

    def at(self, t: float) -> RefPoint:
        """Evaluate the reference at time ``t`` (s) as a :class:`RefPoint`.

        Parameters
        ----------
        t : float
            Time, s.
        """
        t = float(t)
        if not math.isfinite(t):
            raise InputError(f"t must be finite, got {t!r}")
        if isinstance(self._z, _Piecewise):
            z = self._z.evaluate_scalar(t)
        else:
            z = tuple(float(x[0]) for x in self._z.evaluate(np.array([t])))
        p, p1, _, _ = self._p.evaluate_scalar(t)
        phi = _rocker_angle_derivatives_scalar(*z, self.lever_length)
        return RefPoint(*z, p, p1, *phi)

    def __repr__(self) -> str:
        return (
            f"Reference(duration={self.duration:.4g} s, segments={len(self.segments)}, "
            f"lever_length={self.lever_length} m, workspace={self.workspace} m)"
        )

    # ------------------------------------------------------------------------------------------ constructors
    @classmethod
    def plan(
        cls,
        *,
        start_m: float,
        waypoints_m: Sequence[float],
        dwell_s: float,
        max_velocity: float,
        max_acceleration: float,
        max_jerk: float,
        mean_pressure: float = 4.0 * BAR,
        mean_pressure_waypoints: Sequence[float] | None = None,
        lever_length: float = _MECHANICS.lever_length,
        workspace: float = _MECHANICS.workspace,
        pressure_rate_limits: tuple[float, float, float] = DEFAULT_PRESSURE_RATE_LIMITS,
        lead_in_s: float = 0.0,
    ) -> Reference:
        """Plan synchronous time-optimal jerk-limited moves through waypoints, rest to rest.

        The reference rests at ``start_m`` for ``lead_in_s``, then moves to each waypoint in turn and dwells
        ``dwell_s`` after each move. Each move is one ruckig trajectory of the two degrees of freedom
        (z, p_M), time-synchronised: both start and end together, the slower one sets the duration.

        Parameters
        ----------
        start_m : float
            Carriage position at the start, m, inside [-workspace, workspace].
        waypoints_m : sequence of float
            Carriage positions to visit, m, each inside [-workspace, workspace]; at least one.
        dwell_s : float
            Rest after each move, s, >= 0. ``duration`` = end of the last move + ``dwell_s``.
        max_velocity, max_acceleration, max_jerk : float
            Limits of the carriage motion, m/s, m/s^2, m/s^3, positive and finite.
        mean_pressure : float
            Absolute mean pressure p_M at the start, Pa, within 1e5..7e5 Pa; held all along when
            ``mean_pressure_waypoints`` is None.
        mean_pressure_waypoints : sequence of float, optional
            Absolute p_M to reach together with each waypoint, Pa, one per waypoint, within 1e5..7e5 Pa.
        lever_length : float
            l of phi = atan(z / l), m, positive.
        workspace : float
            Half-width of the accepted z range, m, positive.
        pressure_rate_limits : tuple[float, float, float], optional
            (float, float, float)
            Limits of p_M: rate Pa/s, its derivative Pa/s^2, jerk Pa/s^3, positive
            (default :data:`DEFAULT_PRESSURE_RATE_LIMITS`, 2 bar/s, 20 bar/s^2, 200 bar/s^3).
        lead_in_s : float
            Rest at the start before the first move, s, >= 0.

        Raises
        ------
        ValueError
            Naming the argument and the accepted range.
        """
        lever_length = _positive("lever_length", lever_length, "m")
        workspace = _positive("workspace", workspace, "m")
        z0 = _position("start_m", start_m, workspace)
        targets = [
            _position(f"waypoints_m[{i}]", w, workspace)
            for i, w in enumerate(_sequence("waypoints_m", waypoints_m))
        ]
        dwell = _non_negative("dwell_s", dwell_s, "s")
        lead_in = _non_negative("lead_in_s", lead_in_s, "s")
        vmax = _positive("max_velocity", max_velocity, "m/s")
        amax = _positive("max_acceleration", max_acceleration, "m/s^2")
        jmax = _positive("max_jerk", max_jerk, "m/s^3")
        p0 = _pressure("mean_pressure", mean_pressure)
        if mean_pressure_waypoints is None:
            p_targets = [p0] * len(targets)
        else:
            items = _sequence("mean_pressure_waypoints", mean_pressure_waypoints)
            if len(items) != len(targets):
                raise InputError(
                    f"mean_pressure_waypoints has {len(items)} entries; it needs one per waypoint "
                    f"({len(targets)})"
                )
            p_targets = [_pressure(f"mean_pressure_waypoints[{i}]", p) for i, p in enumerate(items)]
        if isinstance(pressure_rate_limits, str | bytes) or len(pressure_rate_limits) != 3:
            raise InputError(
                "pressure_rate_limits must be (rate Pa/s, rate of rate Pa/s^2, jerk Pa/s^3), "
                f"got {pressure_rate_limits!r}"
            )
        units = ("Pa/s", "Pa/s^2", "Pa/s^3")
        plim = [
            _positive(f"pressure_rate_limits[{i}]", x, u)
            for i, (x, u) in enumerate(zip(pressure_rate_limits, units, strict=True))
        ]

        # ruckig plans p_M in bar so that both degrees of freedom are of order one for its tolerances
        z_rows: list[tuple[float, float, float, float, float]] = [(0.0, z0, 0.0, 0.0, 0.0)]
        p_rows: list[tuple[float, float, float, float, float]] = [(0.0, p0, 0.0, 0.0, 0.0)]
        segments = []
        cursor, z_cur, p_cur = lead_in, z0, p0
        otg = ruckig.Ruckig(2)
        for z_next, p_next in zip(targets, p_targets, strict=True):
            traj = _plan_move(
                otg,
                (z_cur, p_cur / BAR),
                (z_next, p_next / BAR),
                (vmax, plim[0] / BAR),
                (amax, plim[1] / BAR),
                (jmax, plim[2] / BAR),
                move=f"{z_cur!r} m -> {z_next!r} m, {p_cur / BAR!r} bar -> {p_next / BAR!r} bar",
            )
            move = float(traj.duration)
            end = cursor + move
            z_profile, p_profile = traj.profiles[0]
            for rows, profile, scale in ((z_rows, z_profile, 1.0), (p_rows, p_profile, BAR)):
                if profile.brake.duration > 0.0 or profile.accel.duration > 0.0:
                    raise RuntimeError("internal error: a rest-to-rest move should need no brake profile")
                start = cursor
                for k, dur in enumerate(profile.t):
                    if dur > 0.0 and start < end:
                        rows.append(
                            (
                                start,
                                profile.p[k] * scale,
                                profile.v[k] * scale,
                                profile.a[k] * scale,
                                profile.j[k] * scale,
                            )
                        )
                    start += dur
                if start < end:  # a profile shorter than the move rests at its end (never extrapolated)
                    rows.append((start, profile.p[7] * scale, 0.0, 0.0, 0.0))
            z_rows.append((end, z_next, 0.0, 0.0, 0.0))
            p_rows.append((end, p_next, 0.0, 0.0, 0.0))
            segments.append(Segment(cursor, end, z_cur, z_next, p_cur, p_next))
            cursor, z_cur, p_cur = end + dwell, z_next, p_next

        z_curve = _Piecewise(*zip(*z_rows, strict=True))
        p_curve = _Piecewise(*zip(*p_rows, strict=True))
        return cls(z_curve, p_curve, cursor, segments, lever_length, workspace)

    @classmethod
    def sine(
        cls,
        *,
        center_m: float,
        amplitude_m: float,
        period_s: float,
        cycles: float,
        mean_pressure: float = 4.0 * BAR,
        lever_length: float = _MECHANICS.lever_length,
        workspace: float = _MECHANICS.workspace,
        ramp_cycles: float = 1.0,
        lead_in_s: float = 0.0,
        dwell_s: float = 1.0,
        max_velocity: float | None = None,
        max_acceleration: float | None = None,
        max_jerk: float | None = None,
    ) -> Reference:
        """Build a sinusoid about ``center_m`` that starts and ends at rest, with exact derivatives.

        z(t) = center + amplitude * e(tau) * sin(2 pi tau / period) for tau = t - lead_in in
        [0, T = cycles * period], where the window e(tau) = S(tau / T_r) S((T - tau) / T_r),
        T_r = ramp_cycles * period, uses the order-7 smoothstep S (its first three derivatives vanish at
        0 and 1). Position, velocity, acceleration and jerk are therefore continuous, and zero at both ends.
        The mean pressure is constant.

        Parameters
        ----------
        center_m, amplitude_m : float
            Centre (m) and amplitude (m, positive) of the sinusoid; ``|center| + amplitude <= workspace``.
        period_s : float
            Period, s, positive.
        cycles : float
            Number of periods, positive; at least ``2 * ramp_cycles``.
        mean_pressure : float
            Absolute mean pressure, Pa, within 1e5..7e5 Pa.
        lever_length, workspace : float
            As in :meth:`plan`.
        ramp_cycles : float
            Length of the amplitude ramp at each end, in periods, positive.
        lead_in_s, dwell_s : float
            Rest before and after the sinusoid, s, >= 0. ``duration`` = lead_in + cycles * period + dwell.
        max_velocity, max_acceleration, max_jerk : float, optional
            If given, a ValueError is raised when the sinusoid's peak exceeds them.
        """
        lever_length = _positive("lever_length", lever_length, "m")
        workspace = _positive("workspace", workspace, "m")
        center = _position("center_m", center_m, workspace)
        amplitude = _positive("amplitude_m", amplitude_m, "m")
        if abs(center) + amplitude > workspace:
            raise InputError(
                f"center_m = {center!r} m with amplitude_m = {amplitude!r} m leaves the workspace "
                f"[-{workspace}, {workspace}] m: |center_m| + amplitude_m must be <= {workspace} m"
            )
        period = _positive("period_s", period_s, "s")
        n_cycles = _positive("cycles", cycles, "")
        ramp = _positive("ramp_cycles", ramp_cycles, "")
        if 2.0 * ramp > n_cycles:
            raise InputError(f"ramp_cycles = {ramp!r} must be <= cycles / 2 = {n_cycles / 2!r}")
        lead_in = _non_negative("lead_in_s", lead_in_s, "s")
        dwell = _non_negative("dwell_s", dwell_s, "s")
        p0 = _pressure("mean_pressure", mean_pressure)

        length = n_cycles * period
        z_curve = _Sinusoid(center, amplitude, period, lead_in, length, ramp * period)
        p_curve = _Piecewise([0.0], [p0], [0.0], [0.0], [0.0])
        segment = Segment(lead_in, lead_in + length, center, center, p0, p0)
        ref = cls(z_curve, p_curve, lead_in + length + dwell, [segment], lever_length, workspace)

        limits = (
            ("max_velocity", max_velocity, "z_dot", "m/s"),
            ("max_acceleration", max_acceleration, "z_ddot", "m/s^2"),
            ("max_jerk", max_jerk, "z_dddot", "m/s^3"),
        )
        if any(limit is not None for _, limit, _, _ in limits):
            grid = ref.sample(np.linspace(lead_in, lead_in + length, int(400 * n_cycles) + 1))
            for name, limit, key, unit in limits:
                if limit is None:
                    continue
                bound = _positive(name, limit, unit)
                peak = float(np.max(np.abs(grid[key])))
                if peak > bound:
                    raise InputError(
                        f"the sinusoid's peak {key} = {peak:.4g} {unit} exceeds {name} = {bound!r} {unit}: "
                        "reduce amplitude_m or lengthen period_s"
                    )
        return ref
