"""Open-loop replay: drive the twin with recorded valve voltages and record what it does.

This is how a user compares the twin with data recorded on the rig: the same voltage sequence, the same start,
side by side. The input is a CSV, Parquet or MATLAB ``.mat`` file (:mod:`pam_axis.tables`) with (at least) the
columns ``t_s, valve_left_v, valve_right_v``; extra columns are ignored. Time must increase strictly; the
voltages must be finite and inside the range of the valve.

The twin runs in control periods (2 ms). The voltage of each period is the input's sample-and-hold at the
period's start (the latest row with ``t_s <= t``), as a recorded command would have been applied. The output
has one row for the initial state and one after each period, on the input's time base; its valve columns are
the voltages held from that row's time on (as in the input).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pam_axis.errors import InputError
from pam_axis.limits import MAX_SIM_TIME_S
from pam_axis.scenarios.outputs import columns
from pam_axis.tables import TableError, read_table

if TYPE_CHECKING:  # reading and checking an input needs no MuJoCo: the plant is imported by who builds it
    from pam_axis.twin.plant import Twin

#: Columns the input must have.
INPUT_COLUMNS = columns.REPLAY_INPUT
#: Columns of the output ``timeseries.csv`` (true plant values, then what the sensors read), SI.
OUTPUT_COLUMNS = columns.REPLAY_OUTPUT


class ReplayInputError(InputError):
    """The replay input file is unusable; the message is one line naming the file and the line."""


@dataclass(frozen=True)
class ReplayInput:
    """A validated voltage recording: times (s, strictly increasing) and voltages (V), one per row."""

    t: np.ndarray
    valve_left: np.ndarray
    valve_right: np.ndarray

    def voltages_at(self, t: float) -> tuple[float, float]:
        """Sample-and-hold: the voltages of the latest row with ``t_s <= t`` (the first row before it)."""
        i = max(int(np.searchsorted(self.t, t + 1e-12, side="right")) - 1, 0)
        return float(self.valve_left[i]), float(self.valve_right[i])


def read_input(path: str | Path, max_voltage: float = 10.0) -> ReplayInput:
    """Read and validate a replay input: CSV, Parquet or MATLAB ``.mat`` (:mod:`pam_axis.tables`).

    Parameters
    ----------
    path : str or Path
        The recording; columns ``t_s, valve_left_v, valve_right_v`` (others are ignored).
    max_voltage : float
        Highest valve command accepted, V.

    Returns
    -------
    ReplayInput
        The validated times and voltages.

    Raises
    ------
    ReplayInputError
        Missing file or column, a non-numeric or non-finite value, time not strictly increasing, a voltage
        outside 0..``max_voltage``, fewer than two rows.
    """
    try:
        table = read_table(path, INPUT_COLUMNS, min_rows=2)
    except TableError as exc:
        raise ReplayInputError(str(exc)) from None
    t, u_l, u_r = (table.columns[c] for c in INPUT_COLUMNS)
    steps = np.flatnonzero(np.diff(t) <= 0.0)
    if steps.size:
        i = int(steps[0]) + 1
        raise ReplayInputError(
            f"{table.where(i)}: t_s = {float(t[i])!r} does not increase (previous {float(t[i - 1])!r})"
        )
    for col, u in (("valve_left_v", u_l), ("valve_right_v", u_r)):
        bad = np.flatnonzero((u < 0.0) | (u > max_voltage))
        if bad.size:
            i = int(bad[0])
            raise ReplayInputError(
                f"{table.where(i)}: {col} = {float(u[i])!r} V is outside 0..{max_voltage:g} V"
            )
    if t[-1] - t[0] > MAX_SIM_TIME_S:
        raise ReplayInputError(
            f"{table.path}: the recording spans {t[-1] - t[0]:.6g} s; "
            f"a replay covers at most {MAX_SIM_TIME_S:g} s "
            "(split the recording)"
        )
    return ReplayInput(t=t, valve_left=u_l, valve_right=u_r)


@dataclass
class ReplayResult:
    """The replay's series (columns :data:`OUTPUT_COLUMNS`) and, if the twin failed, its error message.

    Parameters
    ----------
    series : dict[str, numpy.ndarray]
        The replay's series, by column.
    error : str or None, optional
        The twin's error message if it failed, else None.
    """

    series: dict[str, np.ndarray]
    error: str | None = None


def replay(
    twin: Twin,
    inputs: ReplayInput,
    progress: Callable[[float], None] | None = None,
) -> ReplayResult:
    """Run the (already reset) ``twin`` open loop through ``inputs``; the twin's callbacks must be installed.

    Parameters
    ----------
    twin : Twin
        The twin at its initial state (time 0 is the input's first ``t_s``).
    inputs : ReplayInput
        The validated voltage recording.
    progress : Callable[[float], None], optional
        Called with the fraction done, now and then.
    """
    from pam_axis.twin.plant import TwinError

    period = twin.params.simulation.control_period
    t0 = float(inputs.t[0])
    periods = math.floor((float(inputs.t[-1]) - t0) / period + 1e-9)
    # Preallocated (memory proportional to the output: 18 float64 columns, 144 bytes a period).
    data = np.empty((periods + 1, len(OUTPUT_COLUMNS)))
    data[0] = _row(twin, t0, inputs.voltages_at(t0))
    n, error = 1, None
    for k in range(periods):
        volts = inputs.voltages_at(t0 + k * period)
        try:
            twin.step(volts)
        except TwinError as exc:
            error = str(exc)
            break
        t_next = t0 + (k + 1) * period
        data[n] = _row(twin, t_next, inputs.voltages_at(t_next))
        n += 1
        if progress is not None and k % 500 == 0:
            progress(k / max(periods, 1))
    return ReplayResult(series={c: data[:n, i].copy() for i, c in enumerate(OUTPUT_COLUMNS)}, error=error)


def _row(twin: Twin, t: float, volts: tuple[float, float]) -> tuple[float, ...]:
    s = twin.state()
    r = twin.sensors()
    return (
        t,
        s.z,
        s.z_dot,
        s.phi,
        s.phi_dot,
        s.p_left,
        s.p_right,
        s.force_left,
        s.force_right,
        s.contraction_left,
        s.contraction_right,
        volts[0],
        volts[1],
        s.spool_left,
        s.spool_right,
        r.z,
        r.p_left,
        r.p_right,
    )
