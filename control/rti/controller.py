"""The RTI controller: the paper's estimator, observer and valve inverse around a stage-cost RTI.

Only the NMPC part of a sample differs from :class:`pam_axis.control.controller.Controller`: instead of the
minimum-norm Newton step on the end-point error (eq. 12-17), one Gauss-Newton QP on the stage cost over the
whole horizon (:mod:`pam_axis.control.rti.kernel`), warm-started by the shifted solution of the previous
sample.
"""

from __future__ import annotations

import numpy as np

from pam_axis.control.config import ControllerConfig
from pam_axis.control.controller import Controller, ReferenceLike
from pam_axis.control.model import NominalModel
from pam_axis.control.rti.kernel import INFO, INFO_QP_ITER, INFO_QP_STATUS, RtiOptions, RtiWorkspace, rti_step
from pam_axis.control.rti.qp import QP_MAX_ITER


class RtiController(Controller):
    """``method = "rti"``: stage-cost Gauss-Newton real-time iteration, one box-constrained QP per sample.

    The step's statistics are those of :data:`pam_axis.control.rti.kernel.INFO`.

    Parameters
    ----------
    config : ControllerConfig
        Controller settings; the weights come from ``config.rti_*``.
    reference : ReferenceLike
        The planned trajectory, as for :class:`pam_axis.control.controller.Controller`.
    model : NominalModel, optional
        The controller's model; default
        :meth:`NominalModel.nominal <pam_axis.control.model.NominalModel.nominal>`.
    """

    info_layout = INFO

    def __init__(
        self, config: ControllerConfig, reference: ReferenceLike, model: NominalModel | None = None
    ) -> None:
        self._ws = RtiWorkspace(config.horizon)
        self._buffer = self._ws.buffer
        self._wx = np.asarray(config.rti_state_weights, dtype=float)
        # the plain tuple of the options: typed on numba's fast path at each call (see NmpcOptions)
        self._rti_options = tuple(
            RtiOptions(
                config.sample_time,
                self._wx,
                config.rti_input_weight,
                config.rti_rate_weight,
                config.input_scale,
                config.rti_qp_tol,
                config.rti_qp_max_iter,
            )
        )
        self._u_prev = np.zeros(2)
        self._qp_iterations = 0
        self._qp_max_iter_hits = 0
        super().__init__(config, reference, model)

    def _rti(
        self, x0: np.ndarray, tau_hat: float, k: int, u: np.ndarray, ws: RtiWorkspace, info, out
    ) -> None:
        rti_step(
            self.theta, self._rti_options, ws.buffer, x0, tau_hat, u, self._u_prev, self._grid, k, info, out
        )

    def _warm_up_nmpc(self, x0: np.ndarray, u: np.ndarray) -> None:
        """Compile (or load) the RTI kernel only: the paper's NMPC is never built for this method."""
        self._rti(x0, 0.0, 0, u, RtiWorkspace(self.config.horizon), INFO.zeros(), np.zeros(2))

    def reset(self, reading) -> None:
        """Start from a reading as :meth:`pam_axis.control.controller.Controller.reset` does.

        The input-rate memory starts there too.
        """
        super().reset(reading)
        self._u_prev[:] = self._u[0]
        self._qp_iterations = 0
        self._qp_max_iter_hits = 0

    def nmpc_step(self, x0: np.ndarray, tau_hat: float, k: int) -> tuple[float, float]:
        """Compute the NMPC part of a sample by one RTI QP.

        Parameters
        ----------
        x0, tau_hat, k
            As for :meth:`pam_axis.control.controller.Controller.nmpc_step`.
        """
        info, applied = self._info, self._u_applied
        rti_step(
            self.theta, self._rti_options, self._buffer, x0, tau_hat, self._u, self._u_prev, self._grid, k,
            info, applied,
        )  # fmt: skip
        # the applied input is the next sample's previous input: swap the two buffers instead of copying
        self._u_prev, self._u_applied = applied, self._u_prev
        ul, ur = applied.tolist()
        iters, status = info[INFO_QP_ITER : INFO_QP_STATUS + 1].tolist()
        if iters:
            self._qp_iterations += int(iters)
            self._qp_max_iter_hits += status == QP_MAX_ITER
        return ul, ur

    @property
    def stats(self) -> dict:
        """Return the statistics of :attr:`pam_axis.control.controller.Controller.stats` and those of the QP.

        Added: ``mean_qp_iterations`` (interior-point iterations per sample, 0 when the unconstrained optimum
        was feasible) and ``qp_iteration_limit_hits``.
        """
        out = super().stats
        steps = out["steps"]
        out["mean_qp_iterations"] = self._qp_iterations / steps if steps else 0.0
        out["qp_iteration_limit_hits"] = self._qp_max_iter_hits
        return out
