"""Scenarios: what to run, running it closed loop, and what a run leaves behind.

- :mod:`~pam_axis.scenarios.schema` - scenario files: keys, ranges, events and faults;
- :mod:`~pam_axis.scenarios.builtin` - the shipped scenario and sweep files, by name;
- :mod:`~pam_axis.scenarios.closed_loop` - the closed loop (twin -> controller -> twin) and the scenario
  runner;
- :mod:`~pam_axis.scenarios.outputs` - metrics, result files, the run figure;
- :mod:`~pam_axis.scenarios.rerun` - Rerun recordings and the viewer layout;
- :mod:`~pam_axis.scenarios.sweeps` - robustness sweeps, their specs, engines, results and summaries;
- :mod:`~pam_axis.scenarios.replay` - open-loop replay of recorded valve voltages;
- :mod:`~pam_axis.scenarios.cli` - the ``pam-axis`` command line.

Examples
--------
>>> from pam_axis.scenarios import resolve_source, run_scenario
>>> result = run_scenario(resolve_source("nominal"))  # doctest: +SKIP
"""

from pam_axis._lazy import lazy_exports

_EXPORTS = {
    "Scenario": "schema.scenario",
    "ScenarioError": "schema.keys",
    "load_scenario_file": "schema.scenario",
    "resolve_source": "schema.scenario",
    "dump_scenario": "schema.scenario",
    "run_scenario": "closed_loop.runner",
    "RunResult": "closed_loop.runner",
    "simulate": "closed_loop.loop",
    "compute_metrics": "outputs.metrics",
    "SweepSpec": "sweeps.spec",
    "load_spec": "sweeps.spec",
    "run_sweep": "sweeps.run",
    "replay": "replay",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
