"""The controller for a configuration.

``config.method`` picks the NMPC around the shared estimator, observer and valve inverse.
"""

from __future__ import annotations

from pam_axis import _kernel_cache
from pam_axis.control.config import ControllerConfig
from pam_axis.control.controller import Controller, ReferenceLike
from pam_axis.control.model import NominalModel


def make_controller(
    config: ControllerConfig, reference: ReferenceLike, model: NominalModel | None = None
) -> Controller:
    """Build the controller of ``config.method``.

    ``Controller`` for ``method = "paper"``, :class:`~pam_axis.control.rti.controller.RtiController` for
    ``"rti"``. Built under the compile lock (:func:`pam_axis._kernel_cache.compile_lock`): the controller
    compiles its kernels, or loads them from the cache, while it is built.
    """
    with _kernel_cache.compile_lock():
        if config.method == "rti":
            from pam_axis.control.rti.controller import RtiController

            return RtiController(config, reference, model)
        return Controller(config, reference, model)
