"""Bench data files: reading and validating what a test bench recorded, before any fitting starts.

A bench file is a column table (CSV with a header row, Parquet or MATLAB ``.mat``, read by
:func:`pam_axis.tables.read_table`), SI with the unit in the column name (``pressure_pa``); extra columns are
ignored. Every value of a required column must be a finite number. The fits add their own checks (ranges,
excitation) through :meth:`BenchData.require` and :meth:`BenchData.error`. Every problem is a
:class:`BenchDataError` whose message is one line naming the file (and the line or row where there is one).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pam_axis.tables import Table, TableError, read_table


class BenchDataError(TableError):
    """A bench data file that cannot be used for a fit; the message is one line naming the file."""


@dataclass(frozen=True)
class BenchData:
    """The validated columns of one bench file (float arrays of one length) and where they came from.

    Parameters
    ----------
    table : Table
        The columns read from the file, with its path (:mod:`pam_axis.tables`).
    """

    table: Table

    @property
    def path(self) -> Path:
        """The file."""
        return self.table.path

    @property
    def columns(self) -> dict[str, np.ndarray]:
        """The required columns."""
        return self.table.columns

    def __getitem__(self, name: str) -> np.ndarray:
        return self.table.columns[name]

    def __len__(self) -> int:
        return len(self.table)

    def error(self, message: str) -> BenchDataError:
        """Make a :class:`BenchDataError` about this file.

        Parameters
        ----------
        message : str
            What is wrong; the file name is put in front.
        """
        return BenchDataError(f"{self.path}: {message}")

    def require(self, column: str, ok: np.ndarray, what: str) -> None:
        """Raise naming the first row where ``ok`` is false: ``FILE line N: <column> = <value> <what>``.

        Parameters
        ----------
        column : str
            The column checked.
        ok : numpy.ndarray
            One bool per row: whether the row's value is acceptable.
        what : str
            What an acceptable value is, for the message.
        """
        bad = np.flatnonzero(~ok)
        if bad.size:
            i = int(bad[0])
            more = f" (and {bad.size - 1} more rows)" if bad.size > 1 else ""
            value = float(self.columns[column][i])
            raise BenchDataError(f"{self.table.where(i)}: {column} = {value!r} {what}{more}")

    def distinct(self, column: str, resolution: float) -> int:
        """Count the distinct levels of ``column`` (values closer than ``resolution`` count as one).

        Parameters
        ----------
        column : str
            The column.
        resolution : float
            Values closer than this count as one level.
        """
        values = np.sort(self.columns[column])
        return int(1 + np.count_nonzero(np.diff(values) > resolution)) if values.size else 0


def read_bench(path: str | Path, columns: Sequence[str], *, min_rows: int) -> BenchData:
    """Read a bench file and check that it has ``columns``, finite numbers only, and at least ``min_rows``.

    Parameters
    ----------
    path : str or pathlib.Path
        The bench file (CSV, Parquet or MATLAB ``.mat``).
    columns : sequence of str
        The columns the fit needs.
    min_rows : int
        The fewest data rows the fit needs.

    Raises
    ------
    BenchDataError
        Unreadable file or format, a missing column, a value that is not a finite number, fewer than
        ``min_rows`` data rows (the message says how many the fit needs).
    """
    try:
        return BenchData(read_table(path, columns, min_rows=min_rows))
    except BenchDataError:
        raise
    except TableError as exc:
        raise BenchDataError(str(exc)) from None
