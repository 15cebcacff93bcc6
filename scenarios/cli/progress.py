"""Progress of long runs on a terminal, drawn by :mod:`tqdm`; silent when the output is not a terminal.

:mod:`tqdm` is imported only when a bar is drawn: a run whose output is not a terminal does not load it.
"""

from __future__ import annotations

import sys
from typing import Any, TextIO


class ProgressBar:
    """Progress of a run (sim time) or a sweep (samples), on a terminal only.

    Parameters
    ----------
    total : float
        The quantity at completion (e.g. the run's duration in s of sim time, or a sweep's sample count).
    label : str
        Text in front of the bar.
    stream : TextIO, optional
        Where to draw (default ``sys.stderr``).
    enabled : bool, optional
        Draw or not; default: only if ``stream`` is a terminal.
    unit : str
        Unit of ``total`` shown beside the bar.
    min_interval_s : float
        Shortest wall time between redraws, s.

    Notes
    -----
    Use it as a callable, ``bar(done)``, or with :meth:`update`; :meth:`close` ends the line. Rate, elapsed
    time and the estimate of the time left are tqdm's.
    """

    def __init__(
        self,
        total: float,
        label: str = "",
        stream: TextIO | None = None,
        enabled: bool | None = None,
        unit: str = "s",
        min_interval_s: float = 0.1,
    ) -> None:
        stream = sys.stderr if stream is None else stream
        if enabled is None:
            isatty = getattr(stream, "isatty", None)
            enabled = bool(isatty and isatty())
        self.enabled = enabled
        self._bar: Any = None
        if not enabled:
            return
        from tqdm import tqdm

        self._bar = tqdm(
            total=float(total),
            desc=label or None,
            file=stream,
            unit=unit,
            mininterval=min_interval_s,
            bar_format="{desc} [{bar:30}] {percentage:5.1f} % {n:.2f}/{total:.2f} "
            + unit
            + " [{elapsed}<{remaining}]",
            dynamic_ncols=False,
            leave=True,
        )

    def __call__(self, done: float, total: float | None = None) -> None:
        """Report progress, the same as :meth:`update`."""
        self.update(done, total)

    def update(self, done: float, total: float | None = None) -> None:
        """Set the progress to ``done`` (of ``total``, if it changed)."""
        if self._bar is None:
            return
        if total is not None:
            self._bar.total = float(total)
        self._bar.update(float(done) - self._bar.n)

    def close(self) -> None:
        """Finish the line (if anything was drawn)."""
        if self._bar is not None:
            self._bar.close()

    def __enter__(self) -> ProgressBar:
        """Use as a context manager: the bar is closed on exit."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Close the bar."""
        self.close()
