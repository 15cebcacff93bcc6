"""Rig recordings: what the rig's logger writes, one row per control period (writer and validating reader).

Columns (SI): ``t_s`` (s), ``valve_left_v``, ``valve_right_v`` (the commanded voltages, held from ``t_s`` for
one period), ``z_m`` (the encoder reading at ``t_s``: quantised), ``p_left_pa``, ``p_right_pa`` (the pressure
sensors' readings at ``t_s``: absolute, noisy). The file is CSV, Parquet or MATLAB ``.mat``, by its suffix
(:mod:`pam_axis.tables`). ``pam-axis run ... --recording FILE.csv`` writes one from a
closed-loop run of the twin (the readings its controller was given); ``pam-axis identify dynamics`` reads
them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pam_axis.errors import InputError
from pam_axis.limits import MAX_SIM_TIME_S
from pam_axis.tables import FORMATS, TableError, read_table, table_bytes

#: The columns of a recording, in order.
RECORDING_COLUMNS = ("t_s", "valve_left_v", "valve_right_v", "z_m", "p_left_pa", "p_right_pa")
#: Where each column comes from in a closed-loop series (:data:`pam_axis.scenarios.closed_loop.loop.COLUMNS`).
FROM_SERIES = {
    "t_s": "t_s",
    "valve_left_v": "valve_left_v",
    "valve_right_v": "valve_right_v",
    "z_m": "z_sensor_m",
    "p_left_pa": "p_left_sensor_pa",
    "p_right_pa": "p_right_sensor_pa",
}
#: File suffixes a recording may have.
SUFFIXES = tuple(FORMATS)
#: Fewest rows a recording must have.
MIN_ROWS = 50
#: A pressure column that never reaches this, Pa, is in bar (atmosphere is 1e5 Pa; the static fits use the
#: same test).
MIN_PRESSURE_PA = 100.0


class RecordingError(InputError):
    """A recording that cannot be used; the message is one line naming the file (and the line)."""


@dataclass(frozen=True)
class Recording:
    """A validated recording: one array per column of :data:`RECORDING_COLUMNS`.

    Time strictly increasing on a uniform grid (period :attr:`period`).

    Parameters
    ----------
    source : str
        Where the recording comes from (a file name), for messages.
    t : numpy.ndarray
        Time, s.
    valve_left, valve_right : numpy.ndarray
        The commanded valve voltages, V.
    z : numpy.ndarray
        What the encoder read, m.
    p_left, p_right : numpy.ndarray
        What the pressure sensors read, Pa (absolute).
    """

    source: str
    t: np.ndarray
    valve_left: np.ndarray
    valve_right: np.ndarray
    z: np.ndarray
    p_left: np.ndarray
    p_right: np.ndarray

    @property
    def period(self) -> float:
        """The sample period, s."""
        return float(np.median(np.diff(self.t)))

    @property
    def duration(self) -> float:
        """Recorded time, s."""
        return float(self.t[-1] - self.t[0])

    def __len__(self) -> int:
        return len(self.t)


def recording_columns(series: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Return the recording of a closed-loop run's series (the readings and the commanded voltages)."""
    return {c: np.asarray(series[FROM_SERIES[c]], float) for c in RECORDING_COLUMNS}


def recording_bytes(columns: Mapping[str, np.ndarray], suffix: str = ".csv") -> bytes:
    """Encode the recording in the format of ``suffix``: ``.csv``, ``.parquet`` or ``.mat``.

    Through :func:`pam_axis.tables.table_bytes`; floats exactly.
    """
    return table_bytes({c: np.asarray(columns[c], float) for c in RECORDING_COLUMNS}, suffix)


def recording_to_csv(columns: Mapping[str, np.ndarray]) -> str:
    """Format the recording as CSV text (header :data:`RECORDING_COLUMNS`)."""
    return recording_bytes(columns, ".csv").decode("utf-8")


def read_recording(path: str | Path, max_voltage: float = 10.0) -> Recording:
    """Read and validate a recording: CSV, Parquet or MATLAB ``.mat`` (:mod:`pam_axis.tables`).

    Raises
    ------
    RecordingError
        Missing file or column, a non-numeric or non-finite value (:func:`pam_axis.tables.read_table`), time
        not strictly increasing or not on a uniform grid, longer than
        :data:`~pam_axis.limits.MAX_SIM_TIME_S` or more rows than :data:`~pam_axis.limits.MAX_TABLE_ROWS`, a
        voltage outside 0..``max_voltage``, a non-positive pressure or pressures in bar, fewer than
        :data:`MIN_ROWS` rows.
    """
    try:
        table = read_table(path, RECORDING_COLUMNS, min_rows=MIN_ROWS)
    except TableError as exc:
        raise RecordingError(str(exc)) from None
    cols = table.columns
    t = cols["t_s"]
    dt = np.diff(t)
    if not np.all(dt > 0.0):
        i = int(np.argmax(dt <= 0.0)) + 1
        raise RecordingError(
            f"{table.where(i)}: t_s = {float(t[i])!r} does not increase (previous {float(t[i - 1])!r})"
        )
    period = float(np.median(dt))
    if np.max(np.abs(dt - period)) > 1e-6 + 1e-3 * period:
        i = int(np.argmax(np.abs(dt - period))) + 1
        raise RecordingError(
            f"{table.where(i)}: t_s = {float(t[i])!r} is off the recording's sample grid ({period:g} s)"
        )
    for c in ("valve_left_v", "valve_right_v"):
        bad = np.flatnonzero((cols[c] < 0.0) | (cols[c] > max_voltage))
        if bad.size:
            i = int(bad[0])
            raise RecordingError(
                f"{table.where(i)}: {c} = {float(cols[c][i])!r} is outside 0..{max_voltage:g} V"
            )
    duration = float(t[-1] - t[0])
    if duration > MAX_SIM_TIME_S:
        raise RecordingError(
            f"{table.path}: {duration:g} s recorded; at most {MAX_SIM_TIME_S:g} s per recording "
            "(split it into several files)"
        )
    for c in ("p_left_pa", "p_right_pa"):
        bad = np.flatnonzero(cols[c] <= 0.0)
        if bad.size:
            i = int(bad[0])
            raise RecordingError(
                f"{table.where(i)}: {c} = {float(cols[c][i])!r} must be an absolute pressure > 0 Pa"
            )
        if float(np.max(cols[c])) < MIN_PRESSURE_PA:
            raise RecordingError(
                f"{table.path}: {c} goes up to {float(np.max(cols[c])):g}: that looks like bar; give Pa "
                "(absolute)"
            )
    return Recording(
        source=str(path),
        t=t.copy(),
        valve_left=cols["valve_left_v"].copy(),
        valve_right=cols["valve_right_v"].copy(),
        z=cols["z_m"].copy(),
        p_left=cols["p_left_pa"].copy(),
        p_right=cols["p_right_pa"].copy(),
    )
