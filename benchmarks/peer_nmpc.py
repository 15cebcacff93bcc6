"""A standard multiple-shooting NMPC of the linear axis, solved by CasADi + IPOPT: the peer of the benchmark.

This is the formulation a control engineer would set up with the usual tool chain (do-mpc builds the same
kind of problem for a discrete-time model and hands it to IPOPT through ``casadi.nlpsol``):

    min_{X, U}  sum_{k=1..M} |W_x (X_k - x_d(t_k))|^2
                + sum_{k=0..M-1} ( r |W_u (U_k - u_d(t_k))|^2 + r_d |W_u (U_k - U_{k-1})|^2 )
    s.t.        X_0 = x_hat,   X_{k+1} = X_k + t_s f(X_k, U_k, tau_U_hat)      (explicit Euler, eq. 8)
                u_min(p_k) <= U_k <= u_max(p_k)                                (valve capacity)

with t_k = t + k t_s, U_{-1} the input applied at the previous sample, W_u = 1 / :data:`INPUT_SCALE`, the
project's control model f (:mod:`benchmarks.peer_model`, equal to :mod:`pam_axis.control.model`), the same
horizon M and sample time t_s, the desired state x_d and input u_d of the flatness inverse, and the estimate
tau_U_hat of the project's disturbance observer held over the horizon. The input bounds are the ones the
project's NMPC projects onto: the mass flow the nominal valve delivers fully venting / fully filling at the
PREDICTED pressure p_k of stage k (:func:`benchmarks.peer_model.input_bounds_expr`), here as nonlinear
inequality constraints. Decision variables are scaled to order one (states by :data:`STATE_SCALE`, inputs by
:data:`INPUT_SCALE`), as do-mpc's ``scaling`` does.

Warm start (do-mpc style): the previous primal solution and multipliers, shifted by one sample, with IPOPT's
``warm_start_init_point`` and a small initial barrier parameter. MUMPS is the linear solver; ``max_iter``
bounds the work per sample (a real-time setting: the last iterate is applied when the limit is hit).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from benchmarks.peer_model import euler_function, input_bounds_function
from pam_axis.control.model import N_INPUT, N_STATE, NominalModel

#: Scale of the decision variables: phi [rad], phi_dot [rad/s], p_l, p_r [Pa].
STATE_SCALE = np.array([0.1, 1.0, 1.0e5, 1.0e5])
#: Scale of the inputs u = R_L T_0 mdot [Pa m^3/s] (the valves deliver up to about 2e3).
INPUT_SCALE = 1.0e3


@dataclass(frozen=True)
class PeerConfig:
    """Formulation and solver settings of the IPOPT peer.

    Attributes
    ----------
    horizon : int
        M, prediction steps.
    sample_time : float
        t_s, s.
    state_weight : tuple[float, float, float, float]
        W_x, weight of each state error per unit (1/rad, s/rad, 1/Pa, 1/Pa): each error is divided
        by its "acceptable" size (20 urad, i.e. 15 um of carriage; 3.3 mrad/s; 20 mbar).
    input_weight : float
        r, weight of the input deviation from u_d in units of :data:`INPUT_SCALE`.
    rate_weight : float
        r_d, weight of the input change between samples (do-mpc's ``rterm``), U_{-1} being the input
        applied at the previous sample, in units of :data:`INPUT_SCALE`.
    max_iter : int
        IPOPT iteration limit per sample.
    tol : float
        IPOPT convergence tolerance.
    mu_init : float
        Initial barrier parameter of the warm-started solves.

    Notes
    -----
    The weights were tuned on one stroke of the nominal scenario (``benchmarks/README.md``): more weight on
    phi than 1 / 0.1 mrad halves the peer's maximum error, 30x more makes IPOPT hit its iteration limit;
    without the rate penalty the stage cost answers the 5 mbar pressure noise with valve commands that jump by
    about 3 V every sample, r_d = 1000 brings that down to what the project's controller commands.
    """

    horizon: int = 75
    sample_time: float = 0.002
    state_weight: tuple[float, float, float, float] = (1.0 / 2.0e-5, 3.0e2, 1.0 / 2.0e3, 1.0 / 2.0e3)
    input_weight: float = 1.0e-2
    rate_weight: float = 1.0e3
    max_iter: int = 30
    tol: float = 1.0e-6
    mu_init: float = 1.0e-5

    def __post_init__(self) -> None:
        if self.horizon < 1:
            raise ValueError(f"PeerConfig.horizon = {self.horizon!r} must be >= 1")
        if not self.sample_time > 0.0:
            raise ValueError(f"PeerConfig.sample_time = {self.sample_time!r} s must be > 0")
        if len(self.state_weight) != N_STATE or any(not w > 0.0 for w in self.state_weight):
            raise ValueError(
                f"PeerConfig.state_weight = {self.state_weight!r} needs {N_STATE} positive weights"
            )
        if not self.input_weight >= 0.0:
            raise ValueError(f"PeerConfig.input_weight = {self.input_weight!r} must be >= 0")
        if not self.rate_weight >= 0.0:
            raise ValueError(f"PeerConfig.rate_weight = {self.rate_weight!r} must be >= 0")
        if self.max_iter < 1:
            raise ValueError(f"PeerConfig.max_iter = {self.max_iter!r} must be >= 1")


@dataclass
class SolveInfo:
    """What one IPOPT solve did."""

    status: str = ""
    iterations: int = 0
    wall_time_s: float = 0.0
    success: bool = False
    bound_excess: float = 0.0  # how far IPOPT's U_0 lay outside the valve bounds at x0 (within its tolerance)


@dataclass
class SolverStats:
    """Counters over all solves."""

    solves: int = 0
    failures: int = 0
    iteration_limit: int = 0
    iterations: list[int] = field(default_factory=list)
    solver_times: list[float] = field(default_factory=list)  # wall time of each solver call alone, s

    def record(self, info: SolveInfo, iteration_limit: bool) -> None:
        """Count one solve: its iterations, wall time, and whether it failed or hit the iteration limit."""
        self.solves += 1
        self.iterations.append(info.iterations)
        self.solver_times.append(info.wall_time_s)
        if iteration_limit:
            self.iteration_limit += 1
        elif not info.success:
            self.failures += 1


class IpoptNmpc:
    """Multiple-shooting tracking NMPC of the control model, one IPOPT solve per sample.

    Parameters
    ----------
    model : NominalModel
        The controller's nominal model (the same one the project's controller uses).
    config : PeerConfig, optional
        Formulation and solver settings.
    """

    def __init__(self, model: NominalModel, config: PeerConfig | None = None) -> None:
        self.config = cfg = config or PeerConfig()
        self.model = model
        m = cfg.horizon
        step = euler_function(model, cfg.sample_time)
        bounds = input_bounds_function(model)
        sx = ca.DM(STATE_SCALE)
        wx = ca.DM(np.asarray(cfg.state_weight) * STATE_SCALE)  # weight per scaled unit

        xs = ca.SX.sym("xs", N_STATE, m + 1)  # scaled states X / STATE_SCALE
        us = ca.SX.sym("us", N_INPUT, m)  # scaled inputs U / INPUT_SCALE
        x0 = ca.SX.sym("x0", N_STATE)
        xd = ca.SX.sym("xd", N_STATE, m)  # desired states at stages 1..M (SI)
        ud = ca.SX.sym("ud", N_INPUT, m)  # desired inputs at stages 0..M-1 (SI)
        u_prev = ca.SX.sym("u_prev", N_INPUT)  # input applied at the previous sample (SI)
        tau_u = ca.SX.sym("tau_u")

        cost = 0
        # Constraint rows, stage-major: [X_0 - x0], then per stage k
        # [dynamics (4), U_k - u_min (2), U_k - u_max (2)].
        cons = [xs[:, 0] - x0 / sx]
        for k in range(m):
            xk = xs[:, k] * sx
            x_next = step(xk, us[:, k] * INPUT_SCALE, tau_u)
            cons.append(xs[:, k + 1] - x_next / sx)
            lo_l, hi_l = bounds(xk[2])
            lo_r, hi_r = bounds(xk[3])
            cons.append(us[:, k] - ca.vertcat(lo_l, lo_r) / INPUT_SCALE)
            cons.append(us[:, k] - ca.vertcat(hi_l, hi_r) / INPUT_SCALE)
            e = wx * (xs[:, k + 1] - xd[:, k] / sx)
            du = us[:, k] - ud[:, k] / INPUT_SCALE
            rate = us[:, k] - (u_prev / INPUT_SCALE if k == 0 else us[:, k - 1])
            cost += ca.dot(e, e) + cfg.input_weight * ca.dot(du, du) + cfg.rate_weight * ca.dot(rate, rate)
        # Stage-major ordering of the decision vector: [x_0, u_0, x_1, u_1, ..., x_M].
        blocks = []
        for k in range(m):
            blocks += [xs[:, k], us[:, k]]
        blocks.append(xs[:, m])
        w = ca.vertcat(*blocks)
        p = ca.vertcat(x0, ca.vec(xd), ca.vec(ud), tau_u, u_prev)
        opts = {
            "expand": True,
            "print_time": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.linear_solver": "mumps",
            "ipopt.max_iter": cfg.max_iter,
            "ipopt.tol": cfg.tol,
            "ipopt.warm_start_init_point": "yes",
            "ipopt.warm_start_bound_push": 1e-8,
            "ipopt.warm_start_mult_bound_push": 1e-8,
            "ipopt.mu_init": cfg.mu_init,
        }
        self._solver = ca.nlpsol(
            "peer_nmpc", "ipopt", {"x": w, "f": cost, "g": ca.vertcat(*cons), "p": p}, opts
        )

        stride = N_STATE + N_INPUT
        self._n_w = w.shape[0]
        self._g_stride = N_STATE + 2 * N_INPUT
        self._n_g = N_STATE + m * self._g_stride
        self._lbg = np.zeros(self._n_g)
        self._ubg = np.zeros(self._n_g)
        for k in range(m):
            o = N_STATE + k * self._g_stride + N_STATE
            self._ubg[o : o + N_INPUT] = np.inf  # U_k - u_min >= 0
            self._lbg[o + N_INPUT : o + 2 * N_INPUT] = -np.inf  # U_k - u_max <= 0
        self._x_idx = np.array([[k * stride + i for i in range(N_STATE)] for k in range(m + 1)])
        self._u_idx = np.array([[k * stride + N_STATE + i for i in range(N_INPUT)] for k in range(m)])
        self._stride = stride
        self._w0: np.ndarray | None = None
        self._u_prev: np.ndarray | None = None
        self._lam_x0 = np.zeros(self._n_w)
        self._lam_g0 = np.zeros(self._n_g)
        self.last = SolveInfo()
        self.stats = SolverStats()

    @property
    def horizon(self) -> int:
        """M, prediction steps."""
        return self.config.horizon

    def reset(self) -> None:
        """Forget the warm start."""
        self._w0 = None
        self._u_prev = None
        self._lam_x0 = np.zeros(self._n_w)
        self._lam_g0 = np.zeros(self._n_g)
        self.stats = SolverStats()

    def _initial_guess(self, x0: np.ndarray, xd: np.ndarray, ud: np.ndarray) -> np.ndarray:
        """Cold start: the flatness-inverse trajectory (x_0 = x_hat, then x_d; u_d)."""
        w0 = np.empty(self._n_w)
        w0[self._x_idx[0]] = x0 / STATE_SCALE
        w0[self._x_idx[1:]] = xd / STATE_SCALE
        w0[self._u_idx] = ud / INPUT_SCALE
        return w0

    def _shift(self, vec: np.ndarray) -> np.ndarray:
        """Shift a stage-major vector by one stage, repeating the last stage."""
        out = np.empty_like(vec)
        s = self._stride
        out[:-s] = vec[s:]
        out[-s:] = vec[-s:]  # the tail [u_{M-1}, x_M] is repeated
        return out

    def solve(
        self,
        x0: np.ndarray,
        xd: np.ndarray,
        ud: np.ndarray,
        tau_u: float,
    ) -> np.ndarray:
        """One NMPC solve; returns the first input U_0 (Pa m^3/s).

        Parameters
        ----------
        x0 : numpy.ndarray
            Estimated state now, (4,).
        xd : numpy.ndarray
            Desired states at t + k t_s, k = 1..M, shape (M, 4).
        ud : numpy.ndarray
            Desired inputs at t + k t_s, k = 0..M-1, shape (M, 2).
        tau_u : float
            Disturbance torque estimate held over the horizon, N m.
        """
        m = self.config.horizon
        x0 = np.asarray(x0, dtype=float)
        xd = np.asarray(xd, dtype=float)
        ud = np.asarray(ud, dtype=float)
        if x0.shape != (N_STATE,) or xd.shape != (m, N_STATE) or ud.shape != (m, N_INPUT):
            raise ValueError(
                f"solve expects x0 (4,), xd ({m}, 4), ud ({m}, 2); got {x0.shape}, {xd.shape}, {ud.shape}"
            )
        if self._w0 is None:
            w0 = self._initial_guess(x0, xd, ud)
            lam_x0, lam_g0 = self._lam_x0, self._lam_g0
        else:
            w0 = self._shift(self._w0)
            w0[self._x_idx[0]] = x0 / STATE_SCALE
            lam_x0 = self._shift(self._lam_x0)
            g = self._lam_g0
            lam_g0 = np.concatenate([g[:N_STATE], g[N_STATE + self._g_stride :], g[-self._g_stride :]])
        u_prev = ud[0] if self._u_prev is None else self._u_prev
        p = np.concatenate([x0, xd.ravel(), ud.ravel(), [tau_u], u_prev])
        t0 = time.perf_counter()
        sol = self._solver(x0=w0, p=p, lbg=self._lbg, ubg=self._ubg, lam_x0=lam_x0, lam_g0=lam_g0)
        wall = time.perf_counter() - t0
        st = self._solver.stats()
        status = str(st.get("return_status", ""))
        ok = bool(st.get("success", False))
        self.last = SolveInfo(
            status=status, iterations=int(st.get("iter_count", 0)), wall_time_s=wall, success=ok
        )
        self.stats.record(self.last, status == "Maximum_Iterations_Exceeded")
        w = np.asarray(sol["x"]).ravel()
        if np.all(np.isfinite(w)):
            self._w0 = w
            self._lam_x0 = np.asarray(sol["lam_x"]).ravel()
            self._lam_g0 = np.asarray(sol["lam_g"]).ravel()
        else:  # keep nothing from a broken solve
            self._w0 = None
            w = self._initial_guess(x0, xd, ud)
        # IPOPT meets the bound constraints to its tolerance only; the valve cannot deliver more than its
        # bound, so the applied input is trimmed to the bounds at the measured pressures.
        u0 = w[self._u_idx[0]] * INPUT_SCALE
        lo = np.array([self.model.input_bounds(x0[2])[0], self.model.input_bounds(x0[3])[0]])
        hi = np.array([self.model.input_bounds(x0[2])[1], self.model.input_bounds(x0[3])[1]])
        self.last.bound_excess = float(np.max(np.maximum(lo - u0, 0.0) + np.maximum(u0 - hi, 0.0)))
        self._u_prev = np.clip(u0, lo, hi)
        return self._u_prev.copy()


# ----------------------------------------------------------------------------------------------------
# The rti controller's stage-cost OCP (pam_axis.control.rti.kernel) for the structure-exploiting peers
# ----------------------------------------------------------------------------------------------------

#: Augmented state of the stage-cost OCP: the 4 states and the previous input (its rate term stays in-stage).
N_AUG = N_STATE + N_INPUT


@dataclass(frozen=True)
class StageCost:
    """The weights, horizon and sample time of the rti's stage cost, read from a ``ControllerConfig``.

    The cost is that of :mod:`pam_axis.control.rti.kernel`::

        0.5 sum_{i=1..M} |W_x (x_i - x_d,i)|^2
        + 0.5 sum_{i=0..M-1} ( |w_u (u_i - u_d,i) / u_s|^2 + |w_r (u_i - u_{i-1}) / u_s|^2 )

    Attributes
    ----------
    horizon : int
        M, prediction steps.
    sample_time : float
        t_s, s.
    state_weights : numpy.ndarray
        W_x (4,), SI: 1/rad, s/rad, 1/Pa, 1/Pa.
    input_weight, rate_weight : float
        w_u, w_r per ``input_scale``.
    input_scale : float
        u_s, Pa m^3/s.
    """

    horizon: int
    sample_time: float
    state_weights: np.ndarray
    input_weight: float
    rate_weight: float
    input_scale: float

    @classmethod
    def from_config(cls, config) -> StageCost:
        """Read the stage cost of a :class:`pam_axis.control.config.ControllerConfig` (``rti_*``)."""
        return cls(
            horizon=int(config.horizon),
            sample_time=float(config.sample_time),
            state_weights=np.asarray(config.rti_state_weights, dtype=float),
            input_weight=float(config.rti_input_weight),
            rate_weight=float(config.rti_rate_weight),
            input_scale=float(config.input_scale),
        )


def _stage_jacobian_function(model: NominalModel, ts: float) -> ca.Function:
    """``(x, u, tau_u, m_c) -> (x_next, dx_next/dx, dx_next/du)`` of the explicit-Euler model (SX)."""
    step = euler_function(model, ts, mass_input=True)
    x = ca.SX.sym("x", N_STATE)
    u = ca.SX.sym("u", N_INPUT)
    tau_u = ca.SX.sym("tau_u")
    mc = ca.SX.sym("m_c")
    xn = step(x, u, tau_u, mc)
    return ca.Function("euler_jac", [x, u, tau_u, mc], [xn, ca.jacobian(xn, x), ca.jacobian(xn, u)])


class HpipmRti:
    """The rti's real-time iteration with CasADi's QP interface to HPIPM: one Gauss-Newton QP per sample.

    The same linearisation as :func:`pam_axis.control.rti.kernel.rti_step`: the shifted input sequence,
    clipped to the input bounds at the predicted pressures, is simulated from x_hat (single shooting, no
    defects); the bounds at those pressures are held over the step; the QP in the deviations, with the state
    augmented by the previous input deviation and scaled by :data:`STATE_SCALE` and u_s, is handed to
    ``casadi.conic("hpipm")`` in HPIPM's OCP layout ([z_0 du_0 z_1 du_1 ... z_M], dynamics rows
    ``A_k z_k + B_k du_k - z_{k+1} = 0``, the inputs' bounds and z_0 = 0 as simple bounds). The full step is
    taken, the first input applied, the sequence shifted and u_d at the horizon's end appended. The
    linearisation and the QP data come from one CasADi function (SX virtual machine); the QP solve alone is
    timed in :attr:`SolveInfo.wall_time_s`.

    Parameters
    ----------
    model : NominalModel
        The controller's nominal model.
    cost : StageCost
        The rti's weights, horizon and sample time.
    tol : float, optional
        HPIPM's tolerances on stationarity, equality, inequality and complementarity residuals (1e-8, the
        rti's, is not reached within 30 iterations on a start from rest: CasADi hands every unbounded variable
        to HPIPM with the bound 1e8).
    max_iter : int, optional
        HPIPM's iteration limit.
    """

    def __init__(self, model: NominalModel, cost: StageCost, tol: float = 1e-6, max_iter: int = 30) -> None:
        self.cost = cost
        self.model = model
        m, us = cost.horizon, cost.input_scale
        dsc = STATE_SCALE
        fj = _stage_jacobian_function(model, cost.sample_time)
        bounds = input_bounds_function(model)
        w = cost.state_weights * dsc  # weight per scaled state unit
        wu2, wr2 = cost.input_weight**2, cost.rate_weight**2

        x0 = ca.SX.sym("x0", N_STATE)
        useq = ca.SX.sym("u", N_INPUT, m)
        tau_u = ca.SX.sym("tau_u")
        mc = ca.SX.sym("m_c")
        u_prev = ca.SX.sym("u_prev", N_INPUT)
        xd = ca.SX.sym("xd", N_STATE, m + 1)
        ud = ca.SX.sym("ud", N_INPUT, m + 1)
        # variables [du_0, z_1, du_1, ..., z_M]: z_0 = 0 is left out (stage 0 has no state)
        stride = N_AUG + N_INPUT
        nz = m * stride

        def oz(k: int) -> int:  # offset of z_k, k >= 1
            return N_INPUT + (k - 1) * stride

        def ou(k: int) -> int:  # offset of du_k
            return 0 if k == 0 else oz(k) + N_AUG

        g: list = [ca.SX(0.0)] * nz
        lbx: list = [-np.inf] * nz
        ubx: list = [np.inf] * nz
        a_rows = []
        xb = x0
        ub_prev = u_prev
        ubar, los, his = [], [], []
        scale_in = ca.DM(1.0 / dsc)
        for k in range(m):
            lo_l, hi_l = bounds(xb[2])
            lo_r, hi_r = bounds(xb[3])
            lo, hi = ca.vertcat(lo_l, lo_r), ca.vertcat(hi_l, hi_r)
            uk = ca.fmin(ca.fmax(useq[:, k], lo), hi)
            xn, ja, jb = fj(xb, uk, tau_u, mc)
            b_s = ca.diag(scale_in) @ jb * us
            b_aug = ca.vertcat(b_s, ca.SX.eye(N_INPUT))
            if k == 0:
                row = [b_aug, -ca.SX.eye(N_AUG), ca.SX(N_AUG, nz - N_INPUT - N_AUG)]
            else:
                a_s = ca.diag(scale_in) @ ja @ ca.diag(ca.DM(dsc))
                a_aug = ca.blockcat(
                    [[a_s, ca.SX(N_STATE, N_INPUT)], [ca.SX(N_INPUT, N_STATE), ca.SX(N_INPUT, N_INPUT)]]
                )
                row = [ca.SX(N_AUG, oz(k)), a_aug, b_aug, -ca.SX.eye(N_AUG)]
                rest = nz - oz(k) - stride - N_AUG
                if rest:
                    row.append(ca.SX(N_AUG, rest))
            a_rows.append(ca.horzcat(*row))
            rate = (uk - ub_prev) / us
            eu = (uk - ud[:, k]) / us
            for c in range(N_INPUT):
                if k > 0:
                    g[oz(k) + N_STATE + c] = -wr2 * rate[c]
                g[ou(k) + c] = wr2 * rate[c] + wu2 * eu[c]
                lbx[ou(k) + c] = (lo[c] - uk[c]) / us
                ubx[ou(k) + c] = (hi[c] - uk[c]) / us
            if k > 0:
                for c in range(N_STATE):
                    g[oz(k) + c] = w[c] * cost.state_weights[c] * (xb[c] - xd[c, k])
            xb, ub_prev = xn, uk
            ubar.append(uk)
            los.append(lo)
            his.append(hi)
        for c in range(N_STATE):
            g[oz(m) + c] = w[c] * cost.state_weights[c] * (xb[c] - xd[c, m])
        a_mat = ca.vertcat(*a_rows)
        lbx_sx = ca.vertcat(*[ca.SX(v) if isinstance(v, float) else v for v in lbx])
        ubx_sx = ca.vertcat(*[ca.SX(v) if isinstance(v, float) else v for v in ubx])
        self._qp_data = ca.Function(
            "rti_qp_data",
            [x0, useq, tau_u, mc, u_prev, xd, ud],
            [ca.vertcat(*g), a_mat, lbx_sx, ubx_sx, ca.horzcat(*ubar), ca.horzcat(*los), ca.horzcat(*his)],
        )
        # the constant Hessian, block by block
        h = np.zeros((nz, nz))
        for k in range(m + 1):
            if k > 0:
                for c in range(N_STATE):
                    h[oz(k) + c, oz(k) + c] = w[c] ** 2
            if k < m:
                for c in range(N_INPUT):
                    iu = ou(k) + c
                    h[iu, iu] = wr2 + wu2
                    if k > 0:
                        iv = oz(k) + N_STATE + c
                        h[iv, iv] = wr2
                        h[iv, iu] = h[iu, iv] = -wr2
        self._h = ca.sparsify(ca.DM(h))
        self._a_sp = self._qp_data.sparsity_out(1)
        opts = {
            "N": m,
            "nx": [0] + [N_AUG] * m,
            "nu": [N_INPUT] * m + [0],
            "ng": [0] * (m + 1),
            "hpipm": {
                "iter_max": int(max_iter),
                "res_g_max": tol,
                "res_b_max": tol,
                "res_d_max": tol,
                "res_m_max": tol,
            },
            "print_problem": False,
            "print_time": False,
            "error_on_fail": False,
        }
        self._solver = ca.conic("hpipm_rti", "hpipm", {"h": self._h.sparsity(), "a": self._a_sp}, opts)
        self._n_a = self._a_sp.size1()
        self._du_idx = np.array([[ou(k) + c for c in range(N_INPUT)] for k in range(m)])
        self._u: np.ndarray | None = None
        self._u_prev: np.ndarray | None = None
        self.last = SolveInfo()
        self.stats = SolverStats()

    def reset(self) -> None:
        """Forget the warm start and the counters."""
        self._u = None
        self._u_prev = None
        self.stats = SolverStats()

    def solve_horizon(
        self, x0: np.ndarray, xd: np.ndarray, ud: np.ndarray, tau_u: float, carriage_mass: float
    ) -> np.ndarray:
        """One real-time iteration; returns the applied input (Pa m^3/s).

        Parameters
        ----------
        x0 : numpy.ndarray
            Estimated state now, (4,).
        xd, ud : numpy.ndarray
            Desired states and inputs at t + k t_s, k = 0..M, shapes (M+1, 4) and (M+1, 2).
        tau_u : float
            Disturbance torque estimate held over the horizon, N m.
        carriage_mass : float
            The carriage mass of the controller's model, kg (the online estimate when it is on).
        """
        m = self.cost.horizon
        if self._u is None:
            self._u = np.array(ud[:m].T)
        if self._u_prev is None:
            self._u_prev = np.array(ud[0])
        g, a, lbx, ubx, ubar, lo, hi = self._qp_data(
            x0, self._u, tau_u, carriage_mass, self._u_prev, xd.T, ud.T
        )
        t0 = time.perf_counter()
        sol = self._solver(h=self._h, g=g, a=a, lba=0.0, uba=0.0, lbx=lbx, ubx=ubx)
        wall = time.perf_counter() - t0
        st = self._solver.stats()
        ok = bool(st.get("success", False))
        iters = int(st.get("iter_count", st.get("iter", 0)) or 0)
        self.last = SolveInfo(
            status=str(st.get("return_status", "")), iterations=iters, wall_time_s=wall, success=ok
        )
        self.stats.record(
            self.last, st.get("return_status", "") in ("Maximum iterations reached", "MAX_ITER")
        )
        ubar, lo, hi = np.asarray(ubar), np.asarray(lo), np.asarray(hi)
        z = np.asarray(sol["x"]).ravel()
        if np.all(np.isfinite(z)):
            u = np.clip(ubar + self.cost.input_scale * z[self._du_idx].T, lo, hi)
        else:
            u = ubar
        applied = u[:, 0].copy()
        self._u = np.empty_like(u)
        self._u[:, :-1] = u[:, 1:]
        self._u[:, -1] = ud[m]
        self._u_prev = applied
        return applied


class StageNlp:
    """The rti's stage-cost OCP as a multiple-shooting NLP, solved to convergence by FATROP or IPOPT.

    Same model, horizon, weights and input bounds as :class:`HpipmRti`, but the NLP itself: the bounds at the
    PREDICTED pressures are nonlinear path constraints, and the solver iterates to its tolerance every sample.
    Decision variables in FATROP's stage order [s_0 u_0 s_1 u_1 ... s_M] with the augmented state
    s_k = [x_k / :data:`STATE_SCALE`; v_k] (v_k the previous input, so the rate term is a stage cost and the
    Lagrangian's Hessian keeps FATROP's block structure), inputs scaled by u_s; constraints per stage: the
    dynamics, then the two input bounds; the initial condition s_0 = [x_hat; u_prev] as equal simple
    bounds. Warm start: the previous primal solution and multipliers shifted by one stage (IPOPT with
    ``warm_start_init_point``).

    Parameters
    ----------
    model : NominalModel
        The controller's nominal model.
    cost : StageCost
        The rti's weights, horizon and sample time.
    solver : str
        ``"fatrop"`` or ``"ipopt"``.
    tol : float, optional
        The solver's convergence tolerance.
    max_iter : int, optional
        Iteration limit per sample.
    """

    def __init__(
        self, model: NominalModel, cost: StageCost, solver: str, tol: float = 1e-6, max_iter: int = 50
    ) -> None:
        if solver not in ("fatrop", "ipopt"):
            raise ValueError(f"solver {solver!r}: fatrop or ipopt")
        self.cost = cost
        self.model = model
        self.solver_name = solver
        m, us = cost.horizon, cost.input_scale
        sx = ca.DM(STATE_SCALE)
        step = euler_function(model, cost.sample_time, mass_input=True)
        bounds = input_bounds_function(model)
        wx = ca.DM(cost.state_weights * STATE_SCALE)
        wu2, wr2 = cost.input_weight**2, cost.rate_weight**2
        tau_u = ca.SX.sym("tau_u")
        mc = ca.SX.sym("m_c")
        xd = ca.SX.sym("xd", N_STATE, m + 1)
        ud = ca.SX.sym("ud", N_INPUT, m + 1)
        s = [ca.SX.sym(f"s{k}", N_AUG) for k in range(m + 1)]
        u = [ca.SX.sym(f"u{k}", N_INPUT) for k in range(m)]
        w, g, lbg, ubg = [], [], [], []
        f = 0
        for k in range(m + 1):
            w.append(s[k])
            xk = s[k][:N_STATE] * sx
            if k > 0:
                e = wx * (s[k][:N_STATE] - xd[:, k] / sx)
                f += 0.5 * ca.dot(e, e)
            if k == m:
                break
            w.append(u[k])
            eu = u[k] - ud[:, k] / us
            rate = u[k] - s[k][N_STATE:]
            f += 0.5 * (wu2 * ca.dot(eu, eu) + wr2 * ca.dot(rate, rate))
            xn = step(xk, u[k] * us, tau_u, mc)
            g.append(s[k + 1] - ca.vertcat(xn / sx, u[k]))
            lbg += [0.0] * N_AUG
            ubg += [0.0] * N_AUG
            lo_l, hi_l = bounds(xk[2])
            lo_r, hi_r = bounds(xk[3])
            g.append(u[k] - ca.vertcat(lo_l, lo_r) / us)
            g.append(ca.vertcat(hi_l, hi_r) / us - u[k])
            lbg += [0.0] * (2 * N_INPUT)
            ubg += [np.inf] * (2 * N_INPUT)
        p = ca.vertcat(tau_u, mc, ca.vec(xd), ca.vec(ud))
        nlp = {"x": ca.vertcat(*w), "f": f, "g": ca.vertcat(*g), "p": p}
        if solver == "fatrop":
            opts = {
                "expand": True,
                "print_time": False,
                "structure_detection": "auto",
                "equality": [lo == hi for lo, hi in zip(lbg, ubg, strict=True)],
                "fatrop": {"print_level": 0, "tol": tol, "max_iter": int(max_iter), "mu_init": 1e-5},
            }  # fmt: skip
        else:
            opts = {
                "expand": True,
                "print_time": False,
                "ipopt.print_level": 0,
                "ipopt.sb": "yes",
                "ipopt.linear_solver": "mumps",
                "ipopt.max_iter": int(max_iter),
                "ipopt.tol": tol,
                "ipopt.warm_start_init_point": "yes",
                "ipopt.warm_start_bound_push": 1e-8,
                "ipopt.warm_start_mult_bound_push": 1e-8,
                "ipopt.mu_init": 1e-5,
            }
        self._solver = ca.nlpsol(f"stage_nlp_{solver}", solver, nlp, opts)
        self._lbg, self._ubg = np.array(lbg), np.array(ubg)
        self._stride = N_AUG + N_INPUT
        self._n_w = m * self._stride + N_AUG
        self._u_idx = np.array([[k * self._stride + N_AUG + c for c in range(N_INPUT)] for k in range(m)])
        self._s_idx = np.array([[k * self._stride + c for c in range(N_AUG)] for k in range(m + 1)])
        self._g_stride = N_AUG + 2 * N_INPUT
        self._lbx = np.full(self._n_w, -np.inf)
        self._ubx = np.full(self._n_w, np.inf)
        self.reset()

    def reset(self) -> None:
        """Forget the warm start and the counters."""
        self._w0: np.ndarray | None = None
        self._lam_g0 = np.zeros(self._lbg.size)
        self._lam_x0 = np.zeros(self._n_w)
        self._u_prev: np.ndarray | None = None
        self.last = SolveInfo()
        self.stats = SolverStats()

    def _initial_guess(self, x0: np.ndarray, xd: np.ndarray, ud: np.ndarray) -> np.ndarray:
        us = self.cost.input_scale
        w0 = np.empty(self._n_w)
        w0[self._s_idx[:, :N_STATE]] = xd / STATE_SCALE
        w0[self._s_idx[0, :N_STATE]] = x0 / STATE_SCALE
        w0[self._s_idx[1:, N_STATE:]] = ud[:-1] / us
        w0[self._s_idx[0, N_STATE:]] = ud[0] / us
        w0[self._u_idx] = ud[:-1] / us
        return w0

    def solve_horizon(
        self, x0: np.ndarray, xd: np.ndarray, ud: np.ndarray, tau_u: float, carriage_mass: float
    ) -> np.ndarray:
        """Solve to convergence; returns the applied input (Pa m^3/s). Arguments as for :class:`HpipmRti`."""
        m, us = self.cost.horizon, self.cost.input_scale
        if self._u_prev is None:
            self._u_prev = np.array(ud[0])
        if self._w0 is None:
            w0 = self._initial_guess(x0, xd, ud)
            lam_g0, lam_x0 = self._lam_g0, self._lam_x0
        else:
            st = self._stride
            w0 = np.empty_like(self._w0)
            w0[:-st] = self._w0[st:]
            w0[-st:] = self._w0[-st:]
            w0[self._u_idx[-1]] = ud[m] / us
            w0[self._s_idx[0, :N_STATE]] = x0 / STATE_SCALE
            gs = self._g_stride
            lam_g0 = np.concatenate([self._lam_g0[gs:], self._lam_g0[-gs:]])
            lam_x0 = np.concatenate([self._lam_x0[st:], self._lam_x0[-st:]])
        p = np.concatenate([[tau_u, carriage_mass], xd.T.ravel(order="F"), ud.T.ravel(order="F")])
        # the initial condition s_0 = [x_hat; u_prev] as equal simple bounds
        self._lbx[:N_STATE] = self._ubx[:N_STATE] = x0 / STATE_SCALE
        self._lbx[N_STATE:N_AUG] = self._ubx[N_STATE:N_AUG] = self._u_prev / us
        t0 = time.perf_counter()
        sol = self._solver(
            x0=w0,
            p=p,
            lbx=self._lbx,
            ubx=self._ubx,
            lbg=self._lbg,
            ubg=self._ubg,
            lam_x0=lam_x0,
            lam_g0=lam_g0,
        )
        wall = time.perf_counter() - t0
        stt = self._solver.stats()
        status = str(stt.get("return_status", ""))
        self.last = SolveInfo(
            status=status, iterations=int(stt.get("iter_count", 0)), wall_time_s=wall,
            success=bool(stt.get("success", False)),
        )  # fmt: skip
        self.stats.record(self.last, status in ("Maximum_Iterations_Exceeded", "MAX_ITER"))
        wsol = np.asarray(sol["x"]).ravel()
        if np.all(np.isfinite(wsol)):
            self._w0 = wsol
            self._lam_g0 = np.asarray(sol["lam_g"]).ravel()
            self._lam_x0 = np.asarray(sol["lam_x"]).ravel()
        else:
            self._w0 = None
            wsol = self._initial_guess(x0, xd, ud)
        u0 = wsol[self._u_idx[0]] * us
        lo = np.array([self.model.input_bounds(x0[2])[0], self.model.input_bounds(x0[3])[0]])
        hi = np.array([self.model.input_bounds(x0[2])[1], self.model.input_bounds(x0[3])[1]])
        self.last.bound_excess = float(np.max(np.maximum(lo - u0, 0.0) + np.maximum(u0 - hi, 0.0)))
        self._u_prev = np.clip(u0, lo, hi)
        return self._u_prev.copy()
