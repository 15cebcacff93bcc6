"""Column tables in the file formats of rig software: CSV, Parquet and MATLAB ``.mat``, chosen by the suffix.

A table is a set of named, equally long columns of floats (``t_s``, ``valve_left_v``, ...). The same column
names are used in every format:

- ``.csv`` - a header row of names, one row per sample (UTF-8; a byte-order mark is accepted);
- ``.parquet`` - one numeric column per name (Apache Parquet through :mod:`pyarrow`);
- ``.mat`` - MATLAB level 5 files (``save -v7``, ``-v6`` or ``-v4`` and older; read and written through
  :func:`scipy.io.loadmat` / :func:`scipy.io.savemat`): one vector variable per name, or one struct variable
  holding them as fields. MATLAB v7.3 files are HDF5 files and are refused with a one-line message (save
  them with ``save(..., '-v7')`` or export CSV).

:func:`read_table` validates everything before any work starts (missing column, non-numeric or non-finite
value, wrong shape, too few rows) and raises :class:`TableError` with one line naming the file and the place;
:func:`table_bytes` encodes a table for an atomic write.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pam_axis.errors import InputError, shown
from pam_axis.input_files import check_input_file
from pam_axis.limits import MAX_TABLE_BYTES, MAX_TABLE_ROWS

__all__ = ["FORMATS", "Table", "TableError", "read_table", "table_bytes"]

#: Supported file suffixes and what they are.
FORMATS = {".csv": "CSV", ".parquet": "Parquet", ".mat": "MATLAB level 5 .mat"}
#: Longest CSV field accepted, characters (a number never needs more; a longer field is an error, not a hang).
MAX_CSV_FIELD = 1 << 10
_MAT73_MAGIC = b"MATLAB 7.3 MAT-file"


class TableError(InputError):
    """A table file is unusable; the message is one line naming the file and the place."""


@dataclass(frozen=True)
class Table:
    """Validated columns of one file.

    Attributes
    ----------
    path : Path
        The file the table came from.
    columns : dict[str, numpy.ndarray]
        The requested columns as 1-D float arrays of equal length, in the requested order.
    lines : tuple[int, ...]
        The file's line number of each data row (CSV), empty for binary formats; used by :meth:`where` to name
        a row in messages.
    """

    path: Path
    columns: dict[str, np.ndarray]
    lines: tuple[int, ...] = ()

    def __len__(self) -> int:
        """Return the number of rows."""
        return len(next(iter(self.columns.values()))) if self.columns else 0

    def where(self, row: int) -> str:
        """``FILE line N`` (CSV) or ``FILE row N`` (binary formats, 1-based): where data row ``row`` is."""
        if self.lines:
            return f"{self.path} line {self.lines[row]}"
        return f"{self.path} row {row + 1}"


def _suffix(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        supported = ", ".join(FORMATS)
        raise TableError(
            f"{path}: unsupported file type {path.suffix or '(none)'!r} (supported: {supported})"
        )
    return suffix


def read_table(path: str | Path, required: Sequence[str], *, min_rows: int = 2) -> Table:
    """Read the columns ``required`` of a CSV, Parquet or ``.mat`` file and check them.

    Parameters
    ----------
    path : str or Path
        The file; its suffix selects the format (:data:`FORMATS`).
    required : Sequence[str]
        Column names that must be present; other columns are ignored.
    min_rows : int
        Fewest data rows accepted.

    Returns
    -------
    Table
        The requested columns as finite floats.

    Raises
    ------
    TableError
        Missing or unreadable file, not a regular file or larger than
        :data:`~pam_axis.limits.MAX_TABLE_BYTES` (:func:`pam_axis.input_files.check_input_file`), more rows
        than :data:`~pam_axis.limits.MAX_TABLE_ROWS`, unsupported format, missing column, non-numeric or
        non-finite value, a logical or complex ``.mat`` variable, columns of different lengths, a matrix where
        a vector is expected, fewer than ``min_rows`` rows.
    """
    path = Path(path)
    suffix = _suffix(path)
    check_input_file(path, "table file", MAX_TABLE_BYTES, TableError)
    reader = {".csv": _read_csv, ".parquet": _read_parquet, ".mat": _read_mat}[suffix]
    try:
        table = reader(path, tuple(required))
    except OSError as exc:
        raise TableError(f"{path}: cannot read ({exc.strerror or exc})") from None
    n = len(table)
    if n < min_rows:
        words = {1: "one", 2: "two", 3: "three"}
        raise TableError(f"{path}: needs at least {words.get(min_rows, min_rows)} rows of data, has {n}")
    return table


# ----------------------------------------------------------------------------------------------------------
# CSV
# ----------------------------------------------------------------------------------------------------------


def _read_csv(path: Path, required: tuple[str, ...]) -> Table:
    limit = csv.field_size_limit()
    csv.field_size_limit(MAX_CSV_FIELD)
    try:
        with open(path, encoding="utf-8-sig", newline="") as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            if header is None:
                raise TableError(f"{path}: empty file (expected columns {', '.join(required)})")
            names = [h.strip() for h in header]
            _check_columns(path, names, required)
            idx = [names.index(c) for c in required]
            values: list[list[float]] = [[] for _ in required]
            lines: list[int] = []
            for row in reader:
                if not row or all(not cell.strip() for cell in row):
                    continue
                line_no = reader.line_num
                if len(lines) == MAX_TABLE_ROWS:
                    raise TableError(f"{path}: more than {MAX_TABLE_ROWS} rows of data; at most that many")
                lines.append(line_no)
                for k, (col, i) in enumerate(zip(required, idx, strict=True)):
                    text = row[i].strip() if i < len(row) else ""
                    values[k].append(_number(text, f"{path} line {line_no}: {col}"))
    except csv.Error as exc:
        raise TableError(f"{path}: not a readable CSV file ({exc})") from None
    except UnicodeDecodeError:
        raise TableError(f"{path}: not a text (UTF-8) CSV file") from None
    finally:
        csv.field_size_limit(limit)
    columns = {c: np.asarray(v, dtype=float) for c, v in zip(required, values, strict=True)}
    return Table(path, columns, tuple(lines))


def _number(text: str, where: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise TableError(f"{where} = {shown(text, 40)} is not a number") from None
    if not math.isfinite(value):
        raise TableError(f"{where} = {text if len(text) <= 40 else shown(text, 40)} is not finite")
    return value


# ----------------------------------------------------------------------------------------------------------
# Parquet
# ----------------------------------------------------------------------------------------------------------


def _read_parquet(path: Path, required: tuple[str, ...]) -> Table:
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        schema = pq.read_schema(path)
    except (pa.ArrowException, ValueError) as exc:
        raise TableError(f"{path}: not a readable Parquet file ({_first_line(exc)})") from None
    _check_columns(path, list(schema.names), required)
    try:
        rows = pq.ParquetFile(path).metadata.num_rows
    except (pa.ArrowException, ValueError, OSError) as exc:
        raise TableError(f"{path}: not a readable Parquet file ({_first_line(exc)})") from None
    if rows > MAX_TABLE_ROWS:
        raise TableError(f"{path}: {rows} rows of data; at most {MAX_TABLE_ROWS}")
    try:
        data = pq.read_table(path, columns=list(required))
    except (pa.ArrowException, ValueError) as exc:
        raise TableError(f"{path}: not a readable Parquet file ({_first_line(exc)})") from None
    columns = {}
    for name in required:
        column = data.column(name)
        if not (pa.types.is_floating(column.type) or pa.types.is_integer(column.type)):
            raise TableError(f"{path}: column {name} has type {column.type}, expected numbers")
        if column.null_count:
            raise TableError(f"{path}: column {name} has {column.null_count} missing value(s)")
        columns[name] = np.asarray(column.to_numpy(), dtype=float)
    return _checked(Table(path, columns))


# ----------------------------------------------------------------------------------------------------------
# MATLAB .mat
# ----------------------------------------------------------------------------------------------------------


def _read_mat(path: Path, required: tuple[str, ...]) -> Table:
    import scipy.io

    with open(path, "rb") as fh:
        head = fh.read(128)
    if head.startswith(_MAT73_MAGIC):
        raise TableError(
            f"{path}: MATLAB v7.3 (HDF5) .mat files are not supported; "
            "save with save(..., '-v7') or export CSV"
        )
    if not head.strip(b"\0"):
        raise TableError(f"{path}: empty or all-zero file, not a MATLAB .mat file")
    try:
        raw = scipy.io.loadmat(path, squeeze_me=True, struct_as_record=False)
    except NotImplementedError:  # scipy's word for v7.3 files that lack the usual header text
        raise TableError(
            f"{path}: MATLAB v7.3 (HDF5) .mat files are not supported; save with '-v7'"
        ) from None
    except Exception as exc:  # scipy's reader raises MatReadError, IndexError, ... on bad files
        raise TableError(f"{path}: not a readable MATLAB .mat file ({_first_line(exc)})") from None
    variables = {k: v for k, v in raw.items() if not k.startswith("__")}
    source = variables
    if not all(c in variables for c in required):
        structs = [v for v in variables.values() if isinstance(v, scipy.io.matlab.mat_struct)]
        if len(structs) == 1:
            source = {f: getattr(structs[0], f) for f in structs[0]._fieldnames}
    _check_columns(path, list(source), required, kind="variable")
    if any(np.asarray(source[name]).dtype == np.uint8 for name in required):
        source = _logicals_as_bool(path, source, required)
    columns = {}
    for name in required:
        value = np.asarray(source[name])
        if value.ndim == 1 and value.dtype.kind in "bc":  # logical or complex: refused as in Parquet
            kind = "logical" if value.dtype.kind == "b" else "complex"
            raise TableError(f"{path}: variable {name} is {kind} ({value.dtype}), expected real numbers")
        if value.size > MAX_TABLE_ROWS:
            raise TableError(f"{path}: variable {name} has {value.size} values; at most {MAX_TABLE_ROWS}")
        if value.ndim != 1 or not np.issubdtype(value.dtype, np.number):
            shape = "x".join(map(str, value.shape)) or "scalar"
            raise TableError(
                f"{path}: variable {name} must be a numeric vector, has shape {shape} ({value.dtype})"
            )
        columns[name] = value.astype(float)
    return _checked(Table(path, columns))


def _logicals_as_bool(path: Path, source: dict, required: tuple[str, ...]) -> dict:
    """Tell MATLAB logicals (stored as uint8) from uint8 columns: read again in MATLAB's classes."""
    import scipy.io

    again = scipy.io.loadmat(path, squeeze_me=True, struct_as_record=False, mat_dtype=True)
    variables = {k: v for k, v in again.items() if not k.startswith("__")}
    if not all(c in variables for c in required):
        structs = [v for v in variables.values() if isinstance(v, scipy.io.matlab.mat_struct)]
        if len(structs) == 1:
            variables = {f: getattr(structs[0], f) for f in structs[0]._fieldnames}
    out = dict(source)
    for name in required:
        if np.asarray(source[name]).dtype == np.uint8 and np.asarray(variables.get(name)).dtype == bool:
            out[name] = np.asarray(variables[name])
    return out


# ----------------------------------------------------------------------------------------------------------
# Shared checks and writing
# ----------------------------------------------------------------------------------------------------------


def _check_columns(path: Path, names: Sequence[str], required: Sequence[str], kind: str = "column") -> None:
    missing = [c for c in required if c not in names]
    if missing:
        has = ", ".join(shown(n, 40) if not n.isprintable() or len(n) > 40 else n for n in list(names)[:20])
        has = has or "none"
        raise TableError(f"{path}: missing {kind}(s) {', '.join(missing)} (has {has})")


def _checked(table: Table) -> Table:
    lengths = {len(v) for v in table.columns.values()}
    if len(lengths) > 1:
        raise TableError(f"{table.path}: columns differ in length ({', '.join(map(str, sorted(lengths)))})")
    for name, values in table.columns.items():
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise TableError(f"{table.where(int(bad[0]))}: {name} = {values[bad[0]]} is not finite")
    return table


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def table_bytes(columns: Mapping[str, np.ndarray], suffix: str) -> bytes:
    """Encode columns as a file of the format of ``suffix`` (``.csv``, ``.parquet`` or ``.mat``).

    Parameters
    ----------
    columns : Mapping[str, numpy.ndarray]
        Equally long 1-D columns, in file order.
    suffix : str
        The target file's suffix.

    Returns
    -------
    bytes
        The file's contents (CSV with round-trip precision; Parquet with float64 columns; ``.mat`` level 5
        with one column vector per name).
    """
    arrays = {name: np.asarray(values, dtype=float) for name, values in columns.items()}
    if len({len(a) for a in arrays.values()}) > 1:
        raise InputError("table columns differ in length")
    suffix = suffix.lower()
    if suffix == ".csv":
        lines = [",".join(arrays)]
        rows = (
            np.column_stack(list(arrays.values())).tolist()
            if arrays and len(next(iter(arrays.values())))
            else []
        )
        lines.extend(",".join(map(repr, row)) for row in rows)
        return ("\n".join(lines) + "\n").encode("utf-8")
    if suffix == ".parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        sink = io.BytesIO()
        pq.write_table(pa.table(arrays), sink)
        return sink.getvalue()
    if suffix == ".mat":
        import scipy.io

        sink = io.BytesIO()
        scipy.io.savemat(sink, {k: v.reshape(-1, 1) for k, v in arrays.items()}, format="5", oned_as="column")
        return sink.getvalue()
    raise InputError(f"unsupported table format {suffix!r} (supported: {', '.join(FORMATS)})")
