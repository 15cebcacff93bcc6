"""The plain closed loop: twin sensors -> controller -> valve voltages -> twin, one row per 2 ms sample.

Per sample k at sim time t_k:

1. ``hooks.before_step(t_k, twin)`` - plant events (payload step, supply drop, ...);
2. ``reading = hooks.reading(t_k, twin.sensors())`` - sensor faults;
3. the row of sample k is recorded from the TRUE plant state at t_k (and the reference at t_k);
4. ``v = hooks.voltages(t_k, controller.step(reading))`` - valve faults;
5. ``twin.step(v)`` advances one control period with v held.

The controller is reset on the first reading. A :class:`pam_axis.twin.plant.TwinError` ends the run with
``LoopResult(diverged=True, error=...)`` and the rows recorded so far; the loop has a fixed number of samples,
so it cannot hang.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from pam_axis.scenarios.outputs import columns
from pam_axis.twin.plant import Twin, TwinError
from pam_axis.twin.readings import SensorReading

#: The series columns, in order (true plant values, SI).
COLUMNS = columns.SERIES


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
        The twin raised :class:`TwinError`.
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
        raise ValueError(f"duration_s = {duration_s!r} s must be finite and > 0")
    if rows_every < 1:
        raise ValueError(f"rows_every = {rows_every!r} must be >= 1")
    hooks = hooks if hooks is not None else LoopHooks()
    period = twin.params.simulation.control_period
    n = round(duration_s / period)
    cols = {c: np.full(n, np.nan) for c in COLUMNS}
    ref = controller.reference
    every = max(1, n // 100)
    diverged, error, rows = False, None, 0
    wall0 = time.perf_counter()
    try:
        for k in range(n):
            t = twin.time
            hooks.before_step(t, twin)
            reading = hooks.reading(t, twin.sensors())
            if k == 0:
                controller.reset(reading)
            st = twin.state()
            rp = ref.at(t)
            cols["t_s"][k] = t
            cols["z_m"][k] = st.z
            cols["z_ref_m"][k] = rp.z
            cols["phi_rad"][k] = st.phi
            cols["phi_dot_rad_s"][k] = st.phi_dot
            cols["p_left_pa"][k] = st.p_left
            cols["p_right_pa"][k] = st.p_right
            cols["p_mean_pa"][k] = 0.5 * (st.p_left + st.p_right)
            cols["p_mean_ref_pa"][k] = rp.p_mean
            cols["force_left_n"][k] = st.force_left
            cols["force_right_n"][k] = st.force_right
            cols["z_sensor_m"][k] = reading.z
            cols["p_left_sensor_pa"][k] = reading.p_left
            cols["p_right_sensor_pa"][k] = reading.p_right
            v = controller.step(reading)
            v = hooks.voltages(t, (float(v[0]), float(v[1])))
            last = controller.last
            cols["valve_left_v"][k] = v[0]
            cols["valve_right_v"][k] = v[1]
            cols["tau_u_hat_nm"][k] = last.tau_u_hat
            cols["nmpc_time_s"][k] = last.nmpc_time_s
            rows = k + 1
            twin.step(v)
            if progress is not None and (k + 1) % every == 0:
                progress((k + 1) / n)
            if on_rows is not None and rows % rows_every == 0:
                on_rows(cols, rows)
    except TwinError as exc:
        diverged, error = True, str(exc)
    except ValueError as exc:
        # A non-finite reading reaching the controller, or non-finite voltages reaching the valves: the run
        # fails with its sim time instead of an unexplained traceback.
        text = str(exc)
        diverged, error = True, text if text.startswith("t = ") else f"t = {twin.time:.4f} s: {text}"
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
