"""Scenarios: scenario files, closed-loop runner, metrics, result files, Rerun logging, sweeps and the CLI."""
