"""The IPOPT peer closed around the twin exactly like the project's controller, only the NMPC swapped.

:class:`PeerController` is a :class:`control.controller.Controller` whose NMPC step is replaced by one solve
of :class:`benchmarks.peer_nmpc.IpoptNmpc`. Everything else is the project's, unchanged, for a fair
comparison: the sampled reference, the velocity estimate from the encoder, the disturbance observer (its
tau_U_hat enters the peer's prediction and its x_d / u_d like in the project's NMPC), the flatness inverse
that gives x_d and u_d, and the inverse valve characteristic. ``StepInfo.nmpc_time_s`` covers the same work
as the project's: from the estimated state to the first input (x_d, u_d over the horizon and the IPOPT solve).
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np

from benchmarks.peer_nmpc import IpoptNmpc, PeerConfig
from control.controller import Controller, ControllerConfig, ReferenceLike
from control.flatness import flat_grid
from control.model import NominalModel
from control.valve_inverse import valve_voltage
from twin.readings import SensorReading


class PeerController(Controller):
    """The project's controller with its NMPC replaced by a multiple-shooting NMPC solved by IPOPT.

    Parameters
    ----------
    config : the project's controller settings (sample time, horizon, observer, velocity filter are used).
    reference : the planned trajectory.
    model : the controller's model; default :meth:`NominalModel.nominal`.
    peer : formulation and solver settings of the IPOPT NMPC; its horizon and sample time must match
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

    def step(self, reading: SensorReading) -> tuple[float, float]:
        """One sample: estimate -> observer -> IPOPT NMPC -> valve inverse; returns (v_left, v_right), V.

        The project's :meth:`Controller.step` runs first, so that the velocity estimate (with its prediction),
        the observer and every other part of the sample stay exactly the project's as that code evolves; its
        NMPC result is discarded and its kernel time left out of ``step_time_s``. The peer then solves from
        the same estimated state and disturbance estimate.
        """
        t_start = time.perf_counter()
        super().step(reading)
        project = self.last
        th = self.model.theta
        m = self.config.horizon
        x0 = np.array([project.phi, project.phi_dot, reading.p_left, reading.p_right])
        grid = self.grid
        t_nmpc = time.perf_counter()
        rows = np.minimum(np.arange(project.k, project.k + m + 1), grid.shape[0] - 1)
        flat_grid(th, np.ascontiguousarray(grid[rows]), project.tau_u_hat, self._xd_h, self._ud_h)
        u = self.nmpc.solve(x0, self._xd_h[1:], self._ud_h[:-1], project.tau_u_hat)
        nmpc_time = time.perf_counter() - t_nmpc
        ul, ur = float(u[0]), float(u[1])
        vl = valve_voltage(th, ul, reading.p_left)
        vr = valve_voltage(th, ur, reading.p_right)
        nan = float("nan")
        self.last = dataclasses.replace(
            project,
            u_left=ul,
            u_right=ur,
            v_left=vl,
            v_right=vr,
            cost_before=nan,
            cost_after=nan,
            eta=nan,
            halvings=0,
            fallbacks=0,
            active=0,
            nmpc_time_s=nmpc_time,
            step_time_s=time.perf_counter() - t_start - project.nmpc_time_s,
        )
        return vl, vr
