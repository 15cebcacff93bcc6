"""One Gauss-Newton real-time iteration of the stage-cost NMPC, compiled: linearise, QP, solve, shift.

Problem at sample k (x_i = predicted state at t_{k+i}, u_i = input applied over [t_{k+i}, t_{k+i+1}])::

    min  0.5 sum_{i=1..M} |W_x (x_i - x_d(t_{k+i}))|^2
       + 0.5 sum_{i=0..M-1} ( |w_u (u_i - u_d(t_{k+i})) / u_s|^2 + |w_r (u_i - u_{i-1}) / u_s|^2 )
    s.t. x_0 = x_hat,  x_{i+1} = x_i + t_s f(x_i, u_i, tau_U_hat)            (explicit Euler, eq. 8)
         u_min(p_i) <= u_i <= u_max(p_i)                                       (what the valves deliver)

with u_{-1} the input applied at the previous sample, x_d and u_d from the flatness inverse (eq. 24-29) with
the current disturbance estimate, and u_s the input scale. The real-time iteration linearises once per sample
along the prediction of the shifted input sequence (x_bar, u_bar; single shooting, so the linearised dynamics
have no defects) with the exact Jacobians A_i, B_i (eq. 21-22), evaluates the input bounds at the predicted
pressures and holds them over the step, and takes the full Gauss-Newton step of the resulting QP in (dx, du):

    dx_{i+1} = A_i dx_i + B_i du_i,  dx_0 = 0,   lb_i <= du_i <= ub_i.

The rate term couples u_i and u_{i-1}: the QP's state is augmented by the previous input deviation,
z_i = [D^-1 dx_i; du_{i-1} / u_s] (D: a fixed state scaling for conditioning), so the problem keeps the
stage structure that :func:`pam_axis.control.rti.qp.solve_box_qp` exploits. After the solve the first input is
applied and the sequence is shifted by one sample with u_d appended (eq. 18-19).
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from pam_axis.control.flatness import flat_point
from pam_axis.control.model import euler_step_jac, input_bounds
from pam_axis.control.rti.qp import QP_NOT_CONVEX, qp_work_size, solve_box_qp
from pam_axis.packed import Layout

#: Fixed state scaling D of the QP (rad, rad/s, Pa, Pa): the scaled states are of order one.
STATE_SCALE = np.array([0.1, 1.0, 1.0e5, 1.0e5])
#: D^-1 A D entrywise: the factor D_c / D_r of A_i's entry (r, c) (products per entry, not quotients).
A_SCALE = STATE_SCALE[None, :] / STATE_SCALE[:, None]
NX = 6  # 4 states + the previous input (2)
NU = 2
NA = 4  # the QP's A_i is zero outside its leading 4 x 4 block (the previous input is not propagated by A_i)

#: The statistics an RTI step writes into its info vector: its own (no line search, no fallback solve).
INFO = Layout(
    (
        ("cost0", 1),  # stage cost along the linearisation (x_bar, u_bar)
        ("cost1", 1),  # stage cost predicted by the linearised model after the step
        ("eta", 1),  # 1: full Gauss-Newton step (0: the QP failed, inputs kept)
        ("active", 1),  # inputs at a bound in the solution
        ("qp_iterations", 1),  # interior-point iterations (0: the unconstrained optimum was feasible)
        ("qp_status", 1),  # pam_axis.control.rti.qp status
    )
)
INFO_COST0 = INFO.offset["cost0"]
INFO_COST1 = INFO.offset["cost1"]
INFO_ETA = INFO.offset["eta"]
INFO_ACTIVE = INFO.offset["active"]
INFO_QP_ITER = INFO.offset["qp_iterations"]
INFO_QP_STATUS = INFO.offset["qp_status"]
INFO_SIZE = INFO.size


class RtiOptions(NamedTuple):
    """The RTI's fixed settings, built once per controller and passed to :func:`rti_step` as one argument.

    As with :class:`pam_axis.control.nmpc.NmpcOptions`, the kernel unpacks it by position, and the plain
    tuple of its fields (``tuple(options)``) is what a caller passes once per sample (numba types a plain
    tuple on its fast path).

    Attributes
    ----------
    ts : float
        Sample time t_s, s.
    wx : numpy.ndarray
        State weights W_x (4,), SI: 1/rad, s/rad, 1/Pa, 1/Pa.
    wu : float
        Input weight per ``u_scale``.
    wr : float
        Input-rate weight per ``u_scale``.
    u_scale : float
        Input scale u_s, Pa m^3/s.
    tol : float
        Tolerance of the QP's interior-point iteration.
    max_iter : int
        Most interior-point iterations per QP.
    """

    ts: float
    wx: np.ndarray
    wu: float
    wr: float
    u_scale: float
    tol: float
    max_iter: int


class RtiArrays(NamedTuple):
    """The arrays :func:`rti_step` works in (M the horizon, NX = 6, NU = 2): views of one buffer, in order.

    The QP (:func:`pam_axis.control.rti.qp.solve_box_qp`): the stage matrices ``a`` (M, NX, NX), ``b``
    (M, NX, NU), ``bvec`` (M, NX), ``q`` (M+1, NX, NX), ``s`` (M, NU, NX), ``r`` (M, NU, NU), ``qvec``
    (M+1, NX), ``rvec`` (M, NU), the bounds ``lb``, ``ub`` (M, NU), the start ``z0`` (NX,), the solution
    ``z`` (M+1, NX), ``du`` (M, NU) and its scratch ``work``. The linearisation: the prediction ``xbar``
    (M+1, 4), the reference ``xd`` (M+1, 4) and ``ud`` (M+1, 2), the input bounds ``lo``, ``hi`` (M, 2)
    and one stage's Jacobians ``jac_a`` (4, 4), ``jac_b`` (4, 2).
    """

    a: np.ndarray
    b: np.ndarray
    bvec: np.ndarray
    q: np.ndarray
    s: np.ndarray
    r: np.ndarray
    qvec: np.ndarray
    rvec: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    z0: np.ndarray
    z: np.ndarray
    du: np.ndarray
    work: np.ndarray
    xbar: np.ndarray
    xd: np.ndarray
    ud: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    jac_a: np.ndarray
    jac_b: np.ndarray


def _shapes(m: int) -> tuple[tuple[int, ...], ...]:
    """Return the shape of each :class:`RtiArrays` field for horizon M (the QP scratch ``work`` is flat).

    They size the buffer; the views into it are ``_views``'s (a test holds the two to each other).
    """
    return (
        (m, NX, NX), (m, NX, NU), (m, NX), (m + 1, NX, NX), (m, NU, NX), (m, NU, NU), (m + 1, NX), (m, NU),
        (m, NU), (m, NU), (NX,), (m + 1, NX), (m, NU), (qp_work_size(m, NX, NU),), (m + 1, 4), (m + 1, 4),
        (m + 1, 2), (m, 2), (m, 2), (4, 4), (4, 2),
    )  # fmt: skip


def workspace_size(horizon: int) -> int:
    """Length of the float64 buffer :func:`rti_step` works in for horizon M (all of :class:`RtiArrays`)."""
    return sum(int(np.prod(shape)) for shape in _shapes(int(horizon)))


class RtiWorkspace:
    """Preallocated arrays of one RTI controller (horizon M): the QP and the linearisation.

    One zeroed float64 buffer, :attr:`buffer`, holds them all; the attributes named as the fields of
    :class:`RtiArrays` are views into it, the very views the kernel takes (``_views``, the one place
    the layout is written). :func:`rti_step` takes the buffer: one array is typed on numba's fast path at
    each call, where a tuple of 21 costs about 2 us per call.
    """

    def __init__(self, horizon: int) -> None:
        m = int(horizon)
        #: The workspace :func:`rti_step` takes (zero on creation: the QP's structurally zero entries are
        #: never written).
        self.buffer = np.zeros(workspace_size(m))
        for name, view in zip(RtiArrays._fields, _views(self.buffer, m), strict=True):
            setattr(self, name, view)


@numba.njit(cache=True)
def _views(buf: np.ndarray, m: int) -> tuple[np.ndarray, ...]:
    """Return the :class:`RtiArrays` views into a workspace buffer (:class:`RtiWorkspace`), a plain tuple."""
    o = 0
    a = buf[o : o + m * NX * NX].reshape((m, NX, NX))
    o += m * NX * NX
    b = buf[o : o + m * NX * NU].reshape((m, NX, NU))
    o += m * NX * NU
    bvec = buf[o : o + m * NX].reshape((m, NX))
    o += m * NX
    q = buf[o : o + (m + 1) * NX * NX].reshape((m + 1, NX, NX))
    o += (m + 1) * NX * NX
    s = buf[o : o + m * NU * NX].reshape((m, NU, NX))
    o += m * NU * NX
    r = buf[o : o + m * NU * NU].reshape((m, NU, NU))
    o += m * NU * NU
    qvec = buf[o : o + (m + 1) * NX].reshape((m + 1, NX))
    o += (m + 1) * NX
    rvec = buf[o : o + m * NU].reshape((m, NU))
    o += m * NU
    lb = buf[o : o + m * NU].reshape((m, NU))
    o += m * NU
    ub = buf[o : o + m * NU].reshape((m, NU))
    o += m * NU
    z0 = buf[o : o + NX]
    o += NX
    z = buf[o : o + (m + 1) * NX].reshape((m + 1, NX))
    o += (m + 1) * NX
    du = buf[o : o + m * NU].reshape((m, NU))
    o += m * NU
    nw = qp_work_size(m, NX, NU)
    work = buf[o : o + nw]
    o += nw
    xbar = buf[o : o + (m + 1) * 4].reshape((m + 1, 4))
    o += (m + 1) * 4
    xd = buf[o : o + (m + 1) * 4].reshape((m + 1, 4))
    o += (m + 1) * 4
    ud = buf[o : o + (m + 1) * 2].reshape((m + 1, 2))
    o += (m + 1) * 2
    lo = buf[o : o + m * 2].reshape((m, 2))
    o += m * 2
    hi = buf[o : o + m * 2].reshape((m, 2))
    o += m * 2
    jac_a = buf[o : o + 16].reshape((4, 4))
    o += 16
    jac_b = buf[o : o + 8].reshape((4, 2))
    return a, b, bvec, q, s, r, qvec, rvec, lb, ub, z0, z, du, work, xbar, xd, ud, lo, hi, jac_a, jac_b


@numba.njit(cache=True)
def rti_step(
    th: np.ndarray,
    opts: RtiOptions,
    buf: np.ndarray,
    x0: np.ndarray,
    tau_u: float,
    u: np.ndarray,
    u_prev: np.ndarray,
    grid: np.ndarray,
    k: int,
    info: np.ndarray,
    u_applied: np.ndarray,
) -> None:
    """Run one RTI sample at grid index k.

    ``opts`` are the settings (:class:`RtiOptions` or its plain tuple), ``buf`` the workspace
    (:attr:`RtiWorkspace.buffer`, zero-initialised). ``u`` (M, 2) is the shifted guess
    on entry and the next sample's guess on return; ``u_prev`` (2,) the input applied at the previous
    sample; the applied input goes into ``u_applied``; statistics into ``info`` (:data:`INFO`).
    """
    ts, wx, wu, wr, u_scale, tol, max_iter = opts
    m = u.shape[0]
    a, b, bvec, q, s, r, qvec, rvec, lb, ub, z0, z, du, work, xbar, xd, ud, lo, hi, ja, jb = _views(buf, m)
    n = grid.shape[0]
    for i in range(m + 1):
        j = min(k + i, n - 1)
        rr = flat_point(th, grid[j, 0], grid[j, 1], grid[j, 2], grid[j, 3], grid[j, 4], grid[j, 5], tau_u)
        xd[i, 0], xd[i, 1], xd[i, 2], xd[i, 3] = rr[0], rr[1], rr[2], rr[3]
        ud[i, 0], ud[i, 1] = rr[4], rr[5]
    d0, d1, d2, d3 = STATE_SCALE[0], STATE_SCALE[1], STATE_SCALE[2], STATE_SCALE[3]
    dsc = (d0, d1, d2, d3)
    for c in range(4):
        xbar[0, c] = x0[c]
    cost0 = 0.0
    wu2 = wu * wu
    wr2 = wr * wr
    inv_us = 1.0 / u_scale
    for i in range(m):
        lol, hil = input_bounds(th, xbar[i, 2])
        lor, hir = input_bounds(th, xbar[i, 3])
        lo[i, 0], hi[i, 0], lo[i, 1], hi[i, 1] = lol, hil, lor, hir
        for c in range(2):
            u[i, c] = min(max(u[i, c], lo[i, c]), hi[i, c])
        euler_step_jac(th, xbar[i], u[i], tau_u, ts, xbar[i + 1], ja, jb)
        ai = a[i]
        bi = b[i]
        for rrow in range(4):
            for c in range(4):
                ai[rrow, c] = ja[rrow, c] * A_SCALE[rrow, c]
            bs = u_scale / dsc[rrow]
            for c in range(2):
                bi[rrow, c] = jb[rrow, c] * bs
        # rows 4-5: du_{i-1} <- du_i (A_i's rows and B_i's off-diagonal entries stay zero from the start)
        bi[4, 0] = 1.0
        bi[5, 1] = 1.0
        for c in range(2):
            lb[i, c] = (lo[i, c] - u[i, c]) * inv_us
            ub[i, c] = (hi[i, c] - u[i, c]) * inv_us
    # stage costs: only the entries written here are not zero (Q_i, R_i diagonal, S_i two entries)
    for i in range(m + 1):
        qi = q[i]
        if i >= 1:
            for c in range(4):
                w = wx[c] * dsc[c]
                e = wx[c] * (xbar[i, c] - xd[i, c])
                qi[c, c] = w * w
                qvec[i, c] = w * e
                cost0 += 0.5 * e * e
        if i < m:
            for c in range(2):
                prev = u_prev[c] if i == 0 else u[i - 1, c]
                dc = (u[i, c] - prev) * inv_us
                eu = (u[i, c] - ud[i, c]) * inv_us
                cost0 += 0.5 * (wu2 * eu * eu + wr2 * dc * dc)
                qi[4 + c, 4 + c] = wr2
                qvec[i, 4 + c] = -wr2 * dc
                s[i, c, 4 + c] = -wr2
                r[i, c, c] = wu2 + wr2
                rvec[i, c] = wu2 * eu + wr2 * dc
    for c in range(6):
        z0[c] = 0.0
    status, iters = solve_box_qp(
        a, b, bvec, q, s, r, qvec, rvec, lb, ub, z0, z, du, work, tol, max_iter, NA, NX, NU
    )
    info[INFO_COST0] = cost0
    info[INFO_QP_ITER] = iters
    info[INFO_QP_STATUS] = status
    if status == QP_NOT_CONVEX:
        info[INFO_ETA] = 0.0
        info[INFO_COST1] = cost0
        info[INFO_ACTIVE] = 0.0
    else:
        info[INFO_ETA] = 1.0
        n_act = 0
        for i in range(m):
            for c in range(2):
                v = u[i, c] + u_scale * du[i, c]
                tol_b = 1e-9 * (hi[i, c] - lo[i, c])
                if v <= lo[i, c] + tol_b or v >= hi[i, c] - tol_b:
                    n_act += 1
                u[i, c] = min(max(v, lo[i, c]), hi[i, c])
        info[INFO_ACTIVE] = n_act
        cost1 = 0.0
        for i in range(1, m + 1):
            for c in range(4):
                e = wx[c] * (xbar[i, c] + dsc[c] * z[i, c] - xd[i, c])
                cost1 += 0.5 * e * e
        for i in range(m):
            for c in range(2):
                prev = u_prev[c] if i == 0 else u[i - 1, c]
                dc = (u[i, c] - prev) * inv_us
                eu = (u[i, c] - ud[i, c]) * inv_us
                cost1 += 0.5 * (wu2 * eu * eu + wr2 * dc * dc)
        info[INFO_COST1] = cost1
    u_applied[0], u_applied[1] = u[0, 0], u[0, 1]
    for i in range(m - 1):
        u[i, 0], u[i, 1] = u[i + 1, 0], u[i + 1, 1]
    u[m - 1, 0], u[m - 1, 1] = ud[m, 0], ud[m, 1]
