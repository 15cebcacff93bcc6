"""The controller of the paper: it sees only sensor readings and its own nominal model.

- :mod:`~pam_axis.control.model` - the nominal control model (eq. 1-7 reduced, explicit Euler at 2 ms);
- :mod:`~pam_axis.control.trajectory` - the synchronous, jerk-limited reference for z and mean pressure;
- :mod:`~pam_axis.control.flatness` - the flatness-based inverse model (eq. 24-29), the NMPC's warm start;
- :mod:`~pam_axis.control.nmpc` - the end-point NMPC (one Newton step, Armijo line search);
- :mod:`~pam_axis.control.observer` - the reduced disturbance observer for tau_U;
- :mod:`~pam_axis.control.estimator` - the rate estimate from the encoder;
- :mod:`~pam_axis.control.valve_inverse` - the inverse valve characteristic;
- :mod:`~pam_axis.control.controller` - :class:`~pam_axis.control.controller.Controller`, one 2 ms sample of
  all of the above.

Data path of a sample: encoder + pressures -> estimator -> observer (tau_U) -> NMPC from the flatness warm
start -> mass-flow inputs -> valve inverse -> valve voltages.
"""

from pam_axis._lazy import lazy_exports

_EXPORTS = {
    "Controller": "controller",
    "ControllerConfig": "config",
    "StepInfo": "controller",
    "NominalModel": "model",
    "Reference": "trajectory",
    "DisturbanceObserver": "observer",
    "VelocityEstimator": "estimator",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
