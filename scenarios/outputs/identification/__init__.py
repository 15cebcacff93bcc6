"""What ``pam-axis identify`` writes, beside the run's result writers.

- :mod:`~pam_axis.scenarios.outputs.identification.report`, :mod:`~.toml_out`, :mod:`~.figures` - the static
  fits' ``report.md``, ``identified.toml`` and ``figure.png`` (``identify force|volume|valve``);
- :mod:`~pam_axis.scenarios.outputs.identification.dynamics_report` - the same three for
  ``identify dynamics``.

The fits themselves are in :mod:`pam_axis.twin.identification`.
"""
