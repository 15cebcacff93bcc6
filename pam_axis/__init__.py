"""pam-axis: MuJoCo digital twin of a pneumatic-muscle linear axis and its nonlinear predictive controller.

The distribution installs one namespace; the repository keeps one folder per part:

- :mod:`pam_axis.twin` (``twin/``) - the plant: parameters, the paper's physics formulas and the MuJoCo twin;
- :mod:`pam_axis.control` (``control/``) - the controller: its own nominal model, the trajectory planner, the
  flatness inverse, the NMPC, the disturbance observer and the valve inverse;
- :mod:`pam_axis.scenarios` (``scenarios/``) - scenario files, the closed loop, result files, Rerun, sweeps
  and the ``pam-axis`` command line;
- ``pam_axis.mjcf`` (``mjcf/``) - the MJCF model and scene.

Data path of a run: twin sensors -> controller (estimator, observer, NMPC, valve inverse) -> valve voltages ->
twin, once every 2 ms; the controller only ever sees sensor readings and its own nominal model.
"""

from typing import Any

__all__ = ["__version__"]


def __getattr__(name: str) -> Any:
    """``__version__``, read from the installed distribution's metadata on first use."""
    if name != "__version__":
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    from importlib import metadata

    try:
        return metadata.version("pam-axis")
    except metadata.PackageNotFoundError:  # a source tree that was never installed
        return "0+unknown"
