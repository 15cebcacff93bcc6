"""Identification of the plant's characteristics from bench measurements and rig recordings.

- :mod:`~pam_axis.twin.identification.bench` - reading and validating bench CSV files;
- :mod:`~pam_axis.twin.identification.force` - force characteristic, eq. (7), by linear least squares;
- :mod:`~pam_axis.twin.identification.volume` - volume characteristic, eq. (5), scale pinned by B(1 bar) = 1;
- :mod:`~pam_axis.twin.identification.valve` - the twin's ISO 6358 valve model (C_max, b, overlap, leakage);
- :mod:`~pam_axis.twin.identification.result` - estimates, standard errors, correlations, warnings;
- :mod:`~pam_axis.twin.identification.windows` - the twin over short windows started from measured states
  (the one function a batched rollout can replace);
- :mod:`~pam_axis.twin.identification.dynamics` - prediction-error fit of plant parameters to rig recordings
  (``pam-axis identify dynamics``).

What identification writes (``report.md``, ``identified.toml``, ``figure.png``) is in
:mod:`pam_axis.scenarios.outputs.identification`, beside the run's result writers.

Examples
--------
>>> from pam_axis.twin.identification import fit_force, read_force_bench
>>> result = fit_force(read_force_bench("examples/bench/force.csv"))  # doctest: +SKIP
>>> result.value("muscle", "force_alpha")  # doctest: +SKIP
"""

from pam_axis._lazy import lazy_exports

_EXPORTS = {
    "BenchData": "bench",
    "BenchDataError": "bench",
    "read_bench": "bench",
    "read_force_bench": "force",
    "fit_force": "force",
    "read_volume_bench": "volume",
    "fit_volume": "volume",
    "read_valve_bench": "valve",
    "fit_valve": "valve",
    "Estimate": "result",
    "FitResult": "result",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
