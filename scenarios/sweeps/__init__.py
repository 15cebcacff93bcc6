"""Robustness sweeps: specs, plant/controller variations, execution engines, results store and summary."""
