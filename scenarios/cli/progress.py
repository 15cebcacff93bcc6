"""A small text progress bar for runs on a terminal; silent when the output is not a terminal."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class ProgressBar:
    """Progress of a run in sim time, redrawn at most every ``min_interval_s`` of wall time.

    Parameters
    ----------
    total : the quantity at completion (e.g. the run's duration in s of sim time).
    label : text in front of the bar.
    stream : where to draw (default ``sys.stderr``).
    enabled : draw or not; default: only if ``stream`` is a terminal.
    unit : unit of ``total`` shown beside the bar.

    Use it as a callable, ``bar(done)``, or with :meth:`update`; :meth:`close` ends the line.
    """

    def __init__(
        self,
        total: float,
        label: str = "",
        stream: TextIO | None = None,
        enabled: bool | None = None,
        unit: str = "s",
        width: int = 30,
        min_interval_s: float = 0.1,
    ) -> None:
        self.total = float(total)
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        if enabled is None:
            isatty = getattr(self.stream, "isatty", None)
            enabled = bool(isatty and isatty())
        self.enabled = enabled
        self.unit = unit
        self.width = width
        self.min_interval_s = min_interval_s
        self._start = time.perf_counter()
        self._last_draw = -float("inf")
        self._done = 0.0
        self._drawn = False

    def __call__(self, done: float, total: float | None = None) -> None:
        self.update(done, total)

    def update(self, done: float, total: float | None = None) -> None:
        """Set the progress to ``done`` (of ``total``, if it changed)."""
        if total is not None:
            self.total = float(total)
        self._done = float(done)
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self._last_draw >= self.min_interval_s or self._done >= self.total:
            self._last_draw = now
            self._draw(now)

    def render(self, now: float | None = None) -> str:
        """The bar as one line of text."""
        now = time.perf_counter() if now is None else now
        frac = 0.0 if self.total <= 0 else min(max(self._done / self.total, 0.0), 1.0)
        filled = round(frac * self.width)
        elapsed = now - self._start
        eta = elapsed * (1.0 - frac) / frac if frac > 0 else float("nan")
        eta_text = f"eta {eta:5.1f} s" if eta == eta else "eta   ?  s"
        bar = "#" * filled + "-" * (self.width - filled)
        prefix = f"{self.label} " if self.label else ""
        return (
            f"{prefix}[{bar}] {100 * frac:5.1f} % {self._done:7.2f}/{self.total:.2f} {self.unit} "
            f"{elapsed:6.1f} s {eta_text}"
        )

    def _draw(self, now: float) -> None:
        self.stream.write("\r" + self.render(now))
        self.stream.flush()
        self._drawn = True

    def close(self) -> None:
        """Finish the line (if anything was drawn)."""
        if self.enabled and self._drawn:
            self.stream.write("\n")
            self.stream.flush()
            self._drawn = False

    def __enter__(self) -> ProgressBar:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
