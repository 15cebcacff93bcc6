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
        self.stats.solves += 1
        self.stats.iterations.append(self.last.iterations)
        if status == "Maximum_Iterations_Exceeded":
            self.stats.iteration_limit += 1
        elif not ok:
            self.stats.failures += 1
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
