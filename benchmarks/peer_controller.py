"""The IPOPT peer closed around the twin exactly like the project's controller, only the NMPC swapped.

:class:`PeerController` is a :class:`pam_axis.control.controller.Controller` whose NMPC step is replaced by
one solve of :class:`benchmarks.peer_nmpc.IpoptNmpc`. Everything else is the project's, unchanged, for a fair
comparison: the sampled reference, the velocity estimate from the encoder, the disturbance observer (its
tau_U_hat enters the peer's prediction and its x_d / u_d like in the project's NMPC), the flatness inverse
that gives x_d and u_d, and the inverse valve characteristic. ``StepInfo.nmpc_time_s`` covers the same work
as the project's: from the estimated state to the first input (x_d, u_d over the horizon and the IPOPT solve),
because the peer replaces only :meth:`Controller.nmpc_step`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from benchmarks.common import time_summary
from benchmarks.peer_nmpc import HpipmRti, IpoptNmpc, PeerConfig, StageCost, StageNlp
from pam_axis.control.controller import Controller, ControllerConfig, ReferenceLike
from pam_axis.control.flatness import flat_grid
from pam_axis.control.model import MC, NominalModel
from pam_axis.control.nmpc import INFO_COST0, INFO_COST1, INFO_ETA
from pam_axis.twin.readings import SensorReading


class PeerController(Controller):
    """The project's controller with its NMPC replaced by a multiple-shooting NMPC solved by IPOPT.

    Parameters
    ----------
    config : ControllerConfig
        The project's controller settings (sample time, horizon, observer, velocity filter are used).
    reference : ReferenceLike
        The planned trajectory.
    model : NominalModel, optional
        The controller's model; default :meth:`NominalModel.nominal`.
    peer : PeerConfig, optional
        Formulation and solver settings of the IPOPT NMPC; its horizon and sample time must match
    ``config``.
    """

    def __init__(
        self,
        config: ControllerConfig,
        reference: ReferenceLike,
        model: NominalModel | None = None,
        peer: PeerConfig | None = None,
    ) -> None:
        super().__init__(config, reference, model)
        peer = peer or PeerConfig(horizon=config.horizon, sample_time=config.sample_time)
        if peer.horizon != config.horizon or peer.sample_time != config.sample_time:
            raise ValueError(
                f"peer horizon / sample time ({peer.horizon}, {peer.sample_time} s) must equal the "
                f"controller's ({config.horizon}, {config.sample_time} s)"
            )
        self.nmpc = IpoptNmpc(self.model, peer)
        m = config.horizon
        self._xd_h = np.empty((m + 1, 4))
        self._ud_h = np.empty((m + 1, 2))

    @property
    def stats(self) -> dict[str, Any]:
        """Counters since the last reset: steps, IPOPT failures and iteration-limit hits, iterations."""
        s = self.nmpc.stats
        its = np.asarray(s.iterations, dtype=float)
        return {
            "steps": s.solves,
            "ipopt_failures": s.failures,
            "ipopt_iteration_limit": s.iteration_limit,
            "ipopt_iterations_median": float(np.median(its)) if its.size else 0.0,
            "ipopt_iterations_max": int(its.max()) if its.size else 0,
        }

    def reset(self, reading: SensorReading) -> None:
        """Start at a reading: the project's estimator and observer reset, the IPOPT warm start cleared."""
        super().reset(reading)
        self.nmpc.reset()

    def nmpc_step(self, x0: np.ndarray, tau_hat: float, k: int) -> tuple[float, float]:
        """Compute the peer's NMPC part of a sample: x_d, u_d over the horizon, one warm-started IPOPT solve.

        Everything around it (velocity estimate with its prediction, observer, valve inverse, the restart on a
        non-finite input, the timing in :class:`pam_axis.control.controller.StepInfo`) is the project's
        :meth:`Controller.step`. The project's NMPC statistics do not apply: costs and step width are NaN.
        """
        m = self.config.horizon
        rows = np.minimum(np.arange(k, k + m + 1), self.grid.shape[0] - 1)
        flat_grid(self.model.theta, np.ascontiguousarray(self.grid[rows]), tau_hat, self._xd_h, self._ud_h)
        u = self.nmpc.solve(x0, self._xd_h[1:], self._ud_h[:-1], tau_hat)
        self._info[:] = 0.0
        self._info[[INFO_COST0, INFO_COST1, INFO_ETA]] = np.nan
        return float(u[0]), float(u[1])


#: The solvers of the rti's stage-cost OCP (:class:`StagePeerController`) and their labels.
STAGE_SOLVERS = {
    "hpipm": "CasADi + HPIPM, one SQP iteration (RTI)",
    "fatrop": "CasADi + FATROP, to convergence",
    "ipopt": "CasADi + IPOPT, to convergence",
}


class StagePeerController(Controller):
    """The project's controller with its NMPC replaced by the rti's stage-cost OCP solved by CasADi.

    The OCP is the one of :mod:`pam_axis.control.rti.kernel` (weights ``config.rti_*``, same horizon, input
    bounds at the predicted pressures, warm start by the shift), solved by :class:`benchmarks.peer_nmpc.
    HpipmRti` (``"hpipm"``) or :class:`benchmarks.peer_nmpc.StageNlp` (``"fatrop"``, ``"ipopt"``). The
    estimator, observer, online mass estimate (its value enters the peer's model every sample) and valve
    inverse are the project's, as for :class:`PeerController`.

    Parameters
    ----------
    config : ControllerConfig
        The project's controller settings.
    reference : ReferenceLike
        The planned trajectory.
    solver : str
        A key of :data:`STAGE_SOLVERS`.
    model : NominalModel, optional
        The controller's model; default :meth:`NominalModel.nominal`.
    """

    def __init__(
        self,
        config: ControllerConfig,
        reference: ReferenceLike,
        solver: str,
        model: NominalModel | None = None,
    ) -> None:
        if solver not in STAGE_SOLVERS:
            raise ValueError(f"solver {solver!r}: one of {sorted(STAGE_SOLVERS)}")
        super().__init__(config, reference, model)
        cost = StageCost.from_config(config)
        self.solver = solver
        self.nmpc = HpipmRti(self.model, cost) if solver == "hpipm" else StageNlp(self.model, cost, solver)
        m = config.horizon
        self._xd_h = np.empty((m + 1, 4))
        self._ud_h = np.empty((m + 1, 2))

    @property
    def stats(self) -> dict[str, Any]:
        """Counters since the last reset: steps, failures, iteration-limit hits, iterations, solver time."""
        s = self.nmpc.stats
        its = np.asarray(s.iterations, dtype=float)
        return {
            "steps": s.solves,
            "solver_failures": s.failures,
            "solver_iteration_limit": s.iteration_limit,
            "solver_iterations_median": float(np.median(its)) if its.size else 0.0,
            "solver_iterations_max": int(its.max()) if its.size else 0,
            "solver_time": time_summary(s.solver_times) if s.solver_times else None,
        }

    def reset(self, reading: SensorReading) -> None:
        """Start at a reading: the project's estimator and observer reset, the peer's warm start cleared."""
        super().reset(reading)
        self.nmpc.reset()

    def nmpc_step(self, x0: np.ndarray, tau_hat: float, k: int) -> tuple[float, float]:
        """Compute the peer's NMPC part of a sample: x_d, u_d over the horizon, one solve of the stage OCP."""
        m = self.config.horizon
        rows = np.minimum(np.arange(k, k + m + 1), self.grid.shape[0] - 1)
        flat_grid(self.theta, np.ascontiguousarray(self.grid[rows]), tau_hat, self._xd_h, self._ud_h)
        u = self.nmpc.solve_horizon(x0, self._xd_h, self._ud_h, tau_hat, float(self.theta[MC]))
        self._info[:] = 0.0
        self._info[[INFO_COST0, INFO_COST1, INFO_ETA]] = np.nan
        return float(u[0]), float(u[1])
