"""The plain closed loop: twin sensors -> controller -> valve voltages -> twin, one row per 2 ms sample.

Per sample k at sim time t_k:

1. ``hooks.before_step(t_k, twin)`` - plant events (payload step, supply drop, ...);
2. ``reading = hooks.reading(t_k, twin.sensors())`` - sensor faults;
3. the row of sample k is recorded from the TRUE plant state at t_k (and the reference at t_k);
4. ``v = hooks.voltages(t_k, controller.step(reading))`` - valve faults;
5. ``twin.step(v)`` advances one control period with v held.

The controller is reset on the first reading. A :class:`pam_axis.twin.plant.TwinError` ends the run with
``LoopResult(diverged=True, error=...)`` and the rows recorded so far (a :class:`LoopStopped` from the
controller with ``diverged=False``); the loop has a fixed number of samples,
so it cannot hang.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from pam_axis.errors import InputError, RunError
from pam_axis.scenarios.outputs import columns
from pam_axis.twin.plant import Twin, TwinError
from pam_axis.twin.readings import SensorReading

#: The series columns, in order (true plant values, SI).
COLUMNS = columns.SERIES


#: The order in which a sample writes its row (every column of :data:`COLUMNS`, once).
_ROW = (
    "t_s",
    "z_m",
    "z_ref_m",
    "phi_rad",
    "phi_dot_rad_s",
    "p_left_pa",
    "p_right_pa",
    "p_mean_pa",
    "p_mean_ref_pa",
    "valve_left_v",
    "valve_right_v",
    "force_left_n",
    "force_right_n",
    "z_sensor_m",
    "p_left_sensor_pa",
    "p_right_sensor_pa",
    "tau_u_hat_nm",
    "nmpc_time_s",
    "carriage_mass_hat_kg",
)
if sorted(_ROW) != sorted(COLUMNS):  # pragma: no cover - a column added to COLUMNS must be recorded here
    raise RuntimeError("the closed loop's row layout does not cover COLUMNS")


class LoopStopped(RunError):
    """Raised by the controller to end the run early (its link to a remote controller was lost).

    :func:`simulate` ends the run there as it does when the twin fails, with the message as the error, but the
    run is not counted as diverged.
    """


class LoopHooks:
    """Plant events and sensor / valve faults; the defaults do nothing. Subclass and override."""

    def before_step(self, t: float, twin: Twin) -> None:
        """Change the plant before sample t is read (twin.set_carriage_mass, ...)."""

    def reading(self, t: float, reading: SensorReading) -> SensorReading:
        """Return the reading the controller gets at sample t."""
        return reading

    def voltages(self, t: float, voltages: tuple[float, float]) -> tuple[float, float]:
        """Return the voltages the valves get at sample t."""
        return voltages


@dataclass
class LoopResult:
    """Outcome of :func:`simulate`.

    Attributes
    ----------
    series : dict[str, numpy.ndarray]
        One 1-D array per column of :data:`COLUMNS`, one row per sample.
    diverged : bool
        The twin raised :class:`~pam_axis.twin.plant.TwinError`.
    error : str | None
        Its message (with the sim time), else None.
    wall_time_s : float
        Wall time of the loop, s.
    controller_stats : dict
        ``controller.stats`` at the end.
    """

    series: dict[str, np.ndarray]
    diverged: bool
    error: str | None
    wall_time_s: float
    controller_stats: dict


def simulate(
    twin: Twin,
    controller,
    duration_s: float,
    hooks: LoopHooks | None = None,
    progress: Callable[[float], None] | None = None,
    on_rows: Callable[[Mapping[str, np.ndarray], int], None] | None = None,
    rows_every: int = 250,
) -> LoopResult:
    """Run the closed loop for ``duration_s`` from the twin's current state.

    Parameters
    ----------
    twin : Twin
        The plant, already reset (its callbacks installed, e.g. inside ``with twin:``).
    controller : a :class:`pam_axis.control.controller.Controller` (``reset``, ``step``, ``last``, ``stats``,
        ``reference``).
    duration_s : float
        Simulated time, s (> 0); rounded to whole control periods.
    hooks : LoopHooks, optional
        Plant events and faults (:class:`LoopHooks`).
    progress : Callable[[float], None], optional
        Called with the completed fraction 0..1 now and then (about 100 times a run).
    on_rows : Callable[[Mapping[str, numpy.ndarray], int], None], optional
        Called as ``on_rows(columns, rows)`` every ``rows_every`` samples and once at the end, with the
        columns being filled (full length; only the first ``rows`` entries are valid): to stream a run
        while it is computed (a live Rerun viewer).
    rows_every : int, optional
        Samples between ``on_rows`` calls (>= 1).
    """
    if not (math.isfinite(duration_s) and duration_s > 0.0):
        raise InputError(f"duration_s = {duration_s!r} s must be finite and > 0")
    if rows_every < 1:
        raise InputError(f"rows_every = {rows_every!r} must be >= 1")
    hooks = hooks if hooks is not None else LoopHooks()
    period = twin.params.simulation.control_period
    n = round(duration_s / period)
    # One preallocated table, a column per series (Fortran order: every column is a contiguous array). Each
    # sample writes one row of plain floats; the reference and mean-pressure columns are filled in blocks
    # from the recorded times (vectorised reference sampling) before anyone reads them.
    table = np.full((n, len(_ROW)), np.nan, order="F")
    cols = {c: table[:, _ROW.index(c)] for c in COLUMNS}
    ref = controller.reference
    every = max(1, n // 100)
    diverged, error, rows, filled = False, None, 0, 0

    def fill_derived(upto: int) -> None:
        nonlocal filled
        if upto > filled:
            part = slice(filled, upto)
            sampled = ref.sample(cols["t_s"][part])
            cols["z_ref_m"][part] = sampled["z"]
            cols["p_mean_ref_pa"][part] = sampled["p_mean"]
            cols["p_mean_pa"][part] = 0.5 * (cols["p_left_pa"][part] + cols["p_right_pa"][part])
            filled = upto

    nan = math.nan
    wall0 = time.perf_counter()
    try:
        for k in range(n):
            t = twin.time
            hooks.before_step(t, twin)
            reading = hooks.reading(t, twin.sensors())
            if k == 0:
                controller.reset(reading)
            z, phi, phi_dot, p_left, p_right, f_left, f_right = twin.observables()
            v = controller.step(reading)
            v = hooks.voltages(t, (float(v[0]), float(v[1])))
            last = controller.last
            table[k] = (  # in the order of _ROW
                t, z, nan, phi, phi_dot, p_left, p_right, nan, nan, v[0], v[1], f_left, f_right,
                reading.z, reading.p_left, reading.p_right, last.tau_u_hat, last.nmpc_time_s,
                last.carriage_mass,
            )  # fmt: skip
            rows = k + 1
            twin.step(v)
            if progress is not None and (k + 1) % every == 0:
                progress((k + 1) / n)
            if on_rows is not None and rows % rows_every == 0:
                fill_derived(rows)
                on_rows(cols, rows)
    except TwinError as exc:
        diverged, error = True, str(exc)
    except LoopStopped as exc:
        error = str(exc)
    except ValueError as exc:
        # A non-finite reading reaching the controller, or non-finite voltages reaching the valves: the run
        # fails with its sim time instead of an unexplained traceback.
        text = str(exc)
        diverged, error = True, text if text.startswith("t = ") else f"t = {twin.time:.4f} s: {text}"
    fill_derived(rows)
    if on_rows is not None:
        on_rows(cols, rows)
    series = {c: a[:rows].copy() for c, a in cols.items()}
    if progress is not None and not diverged:
        progress(1.0)
    return LoopResult(
        series=series,
        diverged=diverged,
        error=error,
        wall_time_s=time.perf_counter() - wall0,
        controller_stats=dict(controller.stats),
    )
