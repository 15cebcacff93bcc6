"""Kernels compiled in a background process while a cold start compiles the NMPC in its own.

``python -m pam_axis.control.background [--mass-estimation]`` is started by
:func:`pam_axis.control.methods.make_controller` on a cold kernel cache
(:func:`pam_axis._kernel_cache.in_background`). It compiles, and writes to the cache, the kernels that the run
needs only after the NMPC's: the sample kernels (:func:`pam_axis.control.controller.warm_up_sample_kernels`,
unit :data:`~pam_axis.control.controller.SAMPLE_UNIT`) and the twin's native callbacks (unit
:data:`~pam_axis.twin.actuators.callbacks.TWIN_UNIT`). Each unit is compiled under its compile lock, taken
without waiting: a unit that another process holds is left to it. The run's process takes the same locks
before it uses those kernels, so it waits for this process and then loads them.

What is compiled depends on the types of the arguments only: the nominal model's parameters and a rest state
give the same types as the run's own.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from pam_axis import _kernel_cache


def main(argv: Sequence[str] | None = None) -> int:
    """Compile the sample kernels and the twin's callbacks (each unless another process holds its lock)."""
    args = list(sys.argv[1:] if argv is None else argv)
    _kernel_cache.exit_with_parent()
    from pam_axis.control.config import ControllerConfig
    from pam_axis.control.controller import SAMPLE_UNIT, warm_up_sample_kernels
    from pam_axis.control.model import NominalModel
    from pam_axis.twin.actuators.callbacks import TWIN_UNIT, callbacks_of

    with _kernel_cache.compile_lock(SAMPLE_UNIT, blocking=False) as mine:
        if mine:
            config = ControllerConfig()
            theta = NominalModel.nominal().theta.copy()
            warm_up_sample_kernels(
                theta,
                config.sample_time,
                config.observer_gain,
                "--mass-estimation" in args,
                0.0,
                3.0e5,
                3.0e5,
            )
    with _kernel_cache.compile_lock(TWIN_UNIT, blocking=False) as mine:
        if mine:
            callbacks_of("native")
    return 0


if __name__ == "__main__":
    sys.exit(main())
