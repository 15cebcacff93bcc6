"""Bench data files: reading and validating the CSV a test bench writes, before any fitting starts.

A bench file is a CSV with a header row naming its columns (SI, unit suffix in the name: ``pressure_pa``);
extra columns are ignored, blank lines skipped. Every value of a required column must be a finite number. If
the file has a ``t_s`` column (a logger's time stamp), it must increase strictly. Every problem is reported as
a :class:`BenchDataError` whose message is one line naming the file (and the line and column where there is
one).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: An optional time-stamp column; when present it must increase strictly.
TIME_COLUMN = "t_s"


class BenchDataError(ValueError):
    """A bench data file that cannot be used; the message is one line naming the file."""


@dataclass(frozen=True)
class BenchData:
    """The validated columns of one bench file (float arrays of one length) and where they came from."""

    path: Path
    columns: dict[str, np.ndarray]
    #: The file's line number of each row (for messages).
    lines: np.ndarray

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    def __len__(self) -> int:
        return len(next(iter(self.columns.values())))

    def error(self, message: str) -> BenchDataError:
        """A :class:`BenchDataError` about this file."""
        return BenchDataError(f"{self.path}: {message}")

    def require(self, column: str, ok: np.ndarray, what: str) -> None:
        """Raise naming the first row where ``ok`` is false: ``<column> = <value> <what>``."""
        bad = np.flatnonzero(~ok)
        if bad.size:
            i = int(bad[0])
            more = f" (and {bad.size - 1} more rows)" if bad.size > 1 else ""
            raise BenchDataError(
                f"{self.path} line {self.lines[i]}: {column} = {float(self.columns[column][i])!r} "
                f"{what}{more}"
            )

    def distinct(self, column: str, resolution: float) -> int:
        """The number of distinct levels of ``column`` (values closer than ``resolution`` count as one)."""
        values = np.sort(self.columns[column])
        return int(1 + np.count_nonzero(np.diff(values) > resolution)) if values.size else 0


def read_bench(path: str | Path, columns: Sequence[str], *, min_rows: int) -> BenchData:
    """Read a bench CSV and check that it has ``columns``, finite numbers only, and at least ``min_rows``.

    Raises
    ------
    BenchDataError
        Unreadable file, no header, a missing column, a value that is not a finite number, a ``t_s`` column
        that does not increase strictly, fewer than ``min_rows`` data rows.
    """
    path = Path(path)
    wanted = list(columns)
    try:
        with open(path, encoding="utf-8", newline="") as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            if header is None:
                raise BenchDataError(f"{path}: empty file (expected columns {', '.join(wanted)})")
            names = [h.strip() for h in header]
            missing = [c for c in wanted if c not in names]
            if missing:
                raise BenchDataError(
                    f"{path}: missing column(s) {', '.join(missing)} (has {', '.join(names)})"
                )
            if TIME_COLUMN in names and TIME_COLUMN not in wanted:
                wanted.append(TIME_COLUMN)
            idx = [names.index(c) for c in wanted]
            rows: list[list[float]] = []
            lines: list[int] = []
            for line_no, row in enumerate(reader, start=2):
                if not row or all(not cell.strip() for cell in row):
                    continue
                rows.append(_parse_row(path, line_no, row, wanted, idx))
                lines.append(line_no)
    except OSError as exc:
        raise BenchDataError(f"{path}: cannot read ({exc.strerror or exc})") from None
    except UnicodeDecodeError:
        raise BenchDataError(f"{path}: not a text (UTF-8) CSV file") from None
    if len(rows) < min_rows:
        raise BenchDataError(
            f"{path}: too few points: {len(rows)} rows of data, the fit needs at least {min_rows}"
        )
    data = np.array(rows, dtype=float)
    cols = {c: data[:, i].copy() for i, c in enumerate(wanted)}
    if TIME_COLUMN in cols:
        t = cols[TIME_COLUMN]
        back = np.flatnonzero(np.diff(t) <= 0.0)
        if back.size:
            i = int(back[0]) + 1
            raise BenchDataError(
                f"{path} line {lines[i]}: {TIME_COLUMN} = {float(t[i])!r} does not increase "
                f"(previous {float(t[i - 1])!r})"
            )
    return BenchData(path=path, columns=cols, lines=np.array(lines))


def _parse_row(path: Path, line_no: int, row: list[str], names: list[str], idx: list[int]) -> list[float]:
    values = []
    for col, i in zip(names, idx, strict=True):
        text = row[i].strip() if i < len(row) else ""
        try:
            value = float(text)
        except ValueError:
            raise BenchDataError(f"{path} line {line_no}: {col} = {text!r} is not a number") from None
        if not math.isfinite(value):
            raise BenchDataError(f"{path} line {line_no}: {col} = {text} is not finite")
        values.append(value)
    return values
