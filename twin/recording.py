"""Rig recordings: what the rig's logger writes, one row per control period (writer and validating reader).

Columns (SI): ``t_s`` (s), ``valve_left_v``, ``valve_right_v`` (the commanded voltages, held from ``t_s`` for
one period), ``z_m`` (the encoder reading at ``t_s``: quantised), ``p_left_pa``, ``p_right_pa`` (the pressure
sensors' readings at ``t_s``: absolute, noisy). ``pam-axis run ... --recording FILE.csv`` writes one from a
closed-loop run of the twin (the readings its controller was given); ``pam-axis identify dynamics`` reads
them.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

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
#: Fewest rows a recording must have.
MIN_ROWS = 50


class RecordingError(ValueError):
    """A recording that cannot be used; the message is one line naming the file (and the line)."""


@dataclass(frozen=True)
class Recording:
    """A validated recording: one array per column of :data:`RECORDING_COLUMNS`, time strictly increasing on
    a uniform grid (period :attr:`period`)."""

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
    """The recording of a closed-loop run's series (the readings and the commanded voltages)."""
    return {c: np.asarray(series[FROM_SERIES[c]], float) for c in RECORDING_COLUMNS}


def recording_to_csv(columns: Mapping[str, np.ndarray]) -> str:
    """The recording as CSV text (header :data:`RECORDING_COLUMNS`, floats written exactly)."""
    arrays = [np.asarray(columns[c], float) for c in RECORDING_COLUMNS]
    lines = [",".join(RECORDING_COLUMNS)]
    for row in zip(*(a.tolist() for a in arrays), strict=True):
        lines.append(",".join(repr(v) for v in row))
    return "\n".join(lines) + "\n"


def read_recording(path: str | Path, max_voltage: float = 10.0) -> Recording:
    """Read and validate a recording.

    Raises
    ------
    RecordingError
        Missing file or column, a non-numeric or non-finite value, time not strictly increasing or not on a
        uniform grid, a voltage outside 0..``max_voltage``, a non-positive pressure, fewer than
        :data:`MIN_ROWS` rows.
    """
    path = Path(path)
    try:
        with open(path, encoding="utf-8", newline="") as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            if header is None:
                raise RecordingError(f"{path}: empty file (expected columns {', '.join(RECORDING_COLUMNS)})")
            names = [h.strip() for h in header]
            missing = [c for c in RECORDING_COLUMNS if c not in names]
            if missing:
                raise RecordingError(
                    f"{path}: missing column(s) {', '.join(missing)} (has {', '.join(names)})"
                )
            idx = [names.index(c) for c in RECORDING_COLUMNS]
            rows = []
            for line_no, row in enumerate(reader, start=2):
                if not row or all(not cell.strip() for cell in row):
                    continue
                try:
                    values = [float(row[i]) for i in idx]
                except (ValueError, IndexError):
                    raise RecordingError(f"{path}:{line_no}: not a number in {row!r}") from None
                for c, v in zip(RECORDING_COLUMNS, values, strict=True):
                    if not math.isfinite(v):
                        raise RecordingError(f"{path}:{line_no}: {c} = {v!r} is not finite")
                rows.append(values)
    except OSError as exc:
        raise RecordingError(f"{path}: cannot read the recording ({exc.strerror or exc})") from None
    if len(rows) < MIN_ROWS:
        raise RecordingError(f"{path}: {len(rows)} rows: a recording needs at least {MIN_ROWS}")
    data = np.asarray(rows, float)
    t = data[:, 0]
    dt = np.diff(t)
    if not np.all(dt > 0.0):
        i = int(np.argmax(dt <= 0.0))
        raise RecordingError(
            f"{path}:{i + 3}: t_s = {float(t[i + 1])!r} does not increase (previous {float(t[i])!r})"
        )
    period = float(np.median(dt))
    if np.max(np.abs(dt - period)) > 1e-6 + 1e-3 * period:
        i = int(np.argmax(np.abs(dt - period)))
        raise RecordingError(
            f"{path}:{i + 3}: t_s = {float(t[i + 1])!r} is off the recording's sample grid ({period:g} s)"
        )
    for j, c in ((1, "valve_left_v"), (2, "valve_right_v")):
        bad = np.flatnonzero((data[:, j] < 0.0) | (data[:, j] > max_voltage))
        if bad.size:
            raise RecordingError(
                f"{path}:{bad[0] + 2}: {c} = {float(data[bad[0], j])!r} is outside 0..{max_voltage:g} V"
            )
    for j, c in ((4, "p_left_pa"), (5, "p_right_pa")):
        bad = np.flatnonzero(data[:, j] <= 0.0)
        if bad.size:
            raise RecordingError(
                f"{path}:{bad[0] + 2}: {c} = {float(data[bad[0], j])!r} must be an absolute pressure > 0 Pa"
            )
    return Recording(
        source=str(path),
        t=t.copy(),
        valve_left=data[:, 1].copy(),
        valve_right=data[:, 2].copy(),
        z=data[:, 3].copy(),
        p_left=data[:, 4].copy(),
        p_right=data[:, 5].copy(),
    )
