"""Keeping a loop on the wall clock in CPython, and what the process may do to help it.

:class:`Pacer` waits for each period's tick with a sleep that ends ``Pacer.spin_s`` early and a spin for
the rest (``time.sleep`` alone ends late by tens of microseconds to milliseconds on a loaded machine).
:func:`realtime_process` asks the operating system for what a real-time loop wants - the collector frozen and
off, optionally a CPU of its own and ``SCHED_FIFO`` - and reports what it got: an ordinary user without
CAP_SYS_NICE gets no ``SCHED_FIFO``, and the loop runs all the same.
"""

from __future__ import annotations

import contextlib
import gc
import os
import time
from collections.abc import Iterator

from pam_axis.errors import InputError

__all__ = ["Pacer", "realtime_process"]


class Pacer:
    """Ticks every ``period_s`` of wall time from ``start``.

    Parameters
    ----------
    period_s : float
        The period, s (> 0).
    spin_s : float
        How long before a tick the sleep ends and the spin begins, s (>= 0).
    """

    def __init__(self, period_s: float, spin_s: float = 2e-4) -> None:
        if not period_s > 0.0:
            raise InputError(f"period_s = {period_s!r} must be > 0")
        self.period_s = float(period_s)
        self.spin_s = max(0.0, float(spin_s))
        self.t0 = 0.0

    def start(self) -> float:
        """Take now as tick 0; returns it (``time.perf_counter``, s)."""
        self.t0 = time.perf_counter()
        return self.t0

    def tick(self, k: int) -> float:
        """Wall time of tick ``k``, s."""
        return self.t0 + k * self.period_s

    def wait(self, k: int) -> float:
        """Wait until tick ``k``; returns how late the wait ended, s (>= 0 unless the tick had passed)."""
        target = self.t0 + k * self.period_s
        left = target - time.perf_counter()
        if left > self.spin_s:
            time.sleep(left - self.spin_s)
        now = time.perf_counter()
        while now < target:
            now = time.perf_counter()
        return now - target


@contextlib.contextmanager
def realtime_process(cpu: int | None = None, fifo: bool = False) -> Iterator[dict[str, object]]:
    """Prepare the process for a paced loop; yields what it got, restores everything on exit.

    The garbage collector is frozen (everything allocated so far is never scanned again) and disabled inside
    the block, so that no collection pauses the loop; the loop must then not build reference cycles.

    Parameters
    ----------
    cpu : int, optional
        Pin the process to this CPU (``os.sched_setaffinity``).
    fifo : bool
        Ask for ``SCHED_FIFO`` priority 50 (needs root or CAP_SYS_NICE; refused quietly otherwise).

    Yields
    ------
    dict
        ``gc_frozen`` (bool), ``cpu`` (the CPU set or None), ``sched_fifo`` (bool, granted), ``note`` (why a
        request was refused, or "").
    """
    got: dict[str, object] = {"gc_frozen": True, "cpu": None, "sched_fifo": False, "note": ""}
    notes = []
    affinity = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    policy = os.sched_getscheduler(0) if hasattr(os, "sched_getscheduler") else None
    param = os.sched_getparam(0) if hasattr(os, "sched_getparam") else None
    if cpu is not None:
        try:
            os.sched_setaffinity(0, {cpu})
            got["cpu"] = cpu
        except (OSError, AttributeError) as exc:
            notes.append(f"CPU {cpu}: {exc}")
    if fifo:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(50))
            got["sched_fifo"] = True
        except (OSError, AttributeError) as exc:
            notes.append(f"SCHED_FIFO refused ({exc}); running at normal priority")
    got["note"] = "; ".join(notes)
    was_enabled = gc.isenabled()
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        yield got
    finally:
        if was_enabled:
            gc.enable()
        gc.unfreeze()
        if got["sched_fifo"] and policy is not None and param is not None:
            with contextlib.suppress(OSError):
                os.sched_setscheduler(0, policy, param)
        if got["cpu"] is not None and affinity is not None:
            with contextlib.suppress(OSError):
                os.sched_setaffinity(0, affinity)
