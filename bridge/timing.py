"""The deadline figures of a link run: pre-allocated sample logs and their median / p99 / max."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["SampleLog", "figures"]


class SampleLog:
    """A pre-allocated log of one timing per sample (s); ``add`` allocates nothing.

    Parameters
    ----------
    capacity : int
        Most samples it will hold; more are ignored.
    """

    def __init__(self, capacity: int) -> None:
        self._values = np.full(max(int(capacity), 1), math.nan)
        self._n = 0

    def add(self, value: float) -> None:
        """Log one value."""
        if self._n < self._values.size:
            self._values[self._n] = value
            self._n += 1

    @property
    def values(self) -> np.ndarray:
        """The logged values (a view)."""
        return self._values[: self._n]


def figures(log: SampleLog, name: str) -> dict[str, float]:
    """``{name}_median_s``, ``{name}_p99_s``, ``{name}_max_s`` of the finite values logged (NaN if none)."""
    v = log.values
    v = v[np.isfinite(v)]
    if not v.size:
        return {f"{name}_median_s": math.nan, f"{name}_p99_s": math.nan, f"{name}_max_s": math.nan}
    return {
        f"{name}_median_s": float(np.median(v)),
        f"{name}_p99_s": float(np.percentile(v, 99)),
        f"{name}_max_s": float(np.max(v)),
    }
