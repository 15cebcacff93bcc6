"""The controller for a configuration.

``config.method`` picks the NMPC around the shared estimator, observer and valve inverse.
"""

from __future__ import annotations

import contextlib

from pam_axis import _kernel_cache
from pam_axis.control import model as _model
from pam_axis.control.config import ControllerConfig
from pam_axis.control.controller import Controller, ReferenceLike
from pam_axis.control.model import NominalModel

#: The compile unit (:func:`pam_axis._kernel_cache.compile_lock`) of building a controller: the NMPC of its
#: method, with the model and the flatness inverse it calls.
CONTROL_UNIT = "control"


def make_controller(
    config: ControllerConfig, reference: ReferenceLike, model: NominalModel | None = None
) -> Controller:
    """Build the controller of ``config.method``.

    ``Controller`` for ``method = "paper"``, :class:`~pam_axis.control.rti.controller.RtiController` for
    ``"rti"``. Built under the compile lock of :data:`CONTROL_UNIT`
    (:func:`pam_axis._kernel_cache.compile_lock`): the controller compiles its kernels, or loads them from the
    cache, while it is built. On a cold cache (the method's kernels not yet compiled for these sources,
    :func:`pam_axis._kernel_cache.is_compiled`), a background process (:mod:`pam_axis.control.background`)
    compiles the sample kernels and the twin's callbacks meanwhile, on a second CPU, while this one compiles
    the NMPC; a warm cache starts no process.
    """
    with _kernel_cache.compile_lock(CONTROL_UNIT):
        unit = f"{CONTROL_UNIT}-{config.method}"
        compiled = _kernel_cache.is_compiled(unit, _model.__file__)
        background: contextlib.AbstractContextManager[object] = contextlib.nullcontext()
        if not compiled and _kernel_cache.background_enabled():
            args = ["--mass-estimation"] if config.mass_estimation else []
            background = _kernel_cache.in_background("pam_axis.control.background", args)
        with background:
            controller = _build(config, reference, model)
        if not compiled:
            _kernel_cache.mark_compiled(unit, _model.__file__)
        return controller


def _build(config: ControllerConfig, reference: ReferenceLike, model: NominalModel | None) -> Controller:
    if config.method == "rti":
        from pam_axis.control.rti.controller import RtiController

        return RtiController(config, reference, model)
    return Controller(config, reference, model)
