"""Benchmark scripts of pam-axis (timing and peer comparisons; not part of the installed packages).

Run each from the repository root as ``python -m benchmarks.<name>``; see ``benchmarks/README.md``.
"""
