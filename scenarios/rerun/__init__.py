"""Rerun recordings of runs: entity paths and viewer layout, the model geometry, the series, the sinks."""
