"""The results folder of a sweep: rows written one by one as samples finish, so a killed sweep keeps them.

Layout of ``DIR``:

``sweep.json``
    The resolved spec (plain data) and the column list: a resumed sweep must match it.
``results.csv``
    One row per finished sample, appended and flushed as each one finishes (in completion order while the
    sweep runs, sorted by ``sample`` when it completes). A half-written last line of a killed sweep is dropped
    when the folder is opened again.
``results.parquet``
    The same rows, sorted, written when the sweep completes (temp file + rename).

Values are written with ``repr`` for floats, so they read back bit for bit.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from pam_axis.atomic import write_file
from pam_axis.errors import InputError
from pam_axis.provenance import versions

SPEC_FILE = "sweep.json"
CSV_FILE = "results.csv"
PARQUET_FILE = "results.parquet"


class StoreError(InputError):
    """The results folder cannot be used (exists without ``--resume``, belongs to another sweep, ...)."""


def _format(value: Any, kind: str) -> str:
    if value is None:
        return ""
    if kind == "bool":
        return "true" if value else "false"
    if kind == "int":
        return str(int(value))
    if kind == "float":
        return repr(float(value))
    return " ".join(str(value).split("\n"))  # one line per row


def _parse(text: str, kind: str) -> Any:
    if kind == "str":
        return text or None
    if text == "":
        return None if kind != "float" else math.nan
    if kind == "bool":
        return text == "true"
    if kind == "int":
        return int(text)
    return float(text)


class ResultsStore:
    """Rows of one sweep in ``out_dir``.

    Parameters
    ----------
    out_dir : Path
        The results folder.
    columns : dict
        Column name -> kind (``"int"``, ``"float"``, ``"bool"``, ``"str"``), in file order, ``"sample"``
        first.
    """

    def __init__(self, out_dir: Path, columns: Mapping[str, str]) -> None:
        self.out_dir = Path(out_dir)
        self.columns = dict(columns)
        self.rows: dict[int, dict[str, Any]] = {}
        self._fh: io.TextIOBase | None = None

    # -- opening -------------------------------------------------------------------------------------------

    @staticmethod
    def check_new(out_dir: Path) -> None:
        """:class:`StoreError` if ``out_dir`` already holds sweep results (nothing is written)."""
        out_dir = Path(out_dir)
        if (out_dir / SPEC_FILE).exists() or (out_dir / CSV_FILE).exists():
            raise StoreError(
                f"{out_dir} already holds sweep results: use --resume to complete them, --overwrite to "
                "replace them, or another --out"
            )
        if out_dir.exists() and not out_dir.is_dir():
            raise StoreError(f"--out {out_dir}: exists and is not a directory")
        if out_dir.is_dir() and any(out_dir.iterdir()):
            raise StoreError(f"--out {out_dir}: directory exists and is not empty (choose a new one)")

    @classmethod
    def create(cls, out_dir: Path, columns: Mapping[str, str], spec: Mapping[str, Any]) -> ResultsStore:
        """Create a new results folder; :class:`StoreError` if ``out_dir`` already holds results."""
        out_dir = Path(out_dir)
        cls.check_new(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        store = cls(out_dir, columns)
        write_file(out_dir / SPEC_FILE, store._spec_bytes(spec))
        write_file(out_dir / CSV_FILE, store._header().encode())
        return store

    @classmethod
    def open(cls, out_dir: Path, columns: Mapping[str, str], spec: Mapping[str, Any]) -> ResultsStore:
        """Open an existing results folder of the same sweep, its finished rows loaded (``--resume``)."""
        out_dir = Path(out_dir)
        store = cls(out_dir, columns)
        try:
            recorded = json.loads((out_dir / SPEC_FILE).read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise StoreError(f"{out_dir} holds no sweep to resume (no {SPEC_FILE})") from None
        except (OSError, ValueError) as exc:
            raise StoreError(f"{out_dir}/{SPEC_FILE} cannot be read: {exc}") from None
        expected = json.loads(store._spec_bytes(spec))
        if not isinstance(recorded, dict) or {k: recorded.get(k) for k in ("spec", "columns")} != {
            k: expected[k] for k in ("spec", "columns")
        }:
            raise StoreError(
                f"{out_dir} holds the results of a different sweep "
                "(the spec, its base scenario or a plant or "
                "controller file changed since): resume with the same inputs, or use another --out"
            )
        store._load_csv()
        return store

    def _spec_bytes(self, spec: Mapping[str, Any]) -> bytes:
        # The versions are a record of what produced the rows; a resume compares only spec and columns.
        record = {"spec": spec, "columns": self.columns, "versions": versions()}
        return (json.dumps(record, indent=2) + "\n").encode()

    def _header(self) -> str:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(self.columns)
        return buf.getvalue()

    def _load_csv(self) -> None:
        path = self.out_dir / CSV_FILE
        text = path.read_text(encoding="utf-8") if path.exists() else ""
        if not text.startswith(self._header()):
            text = self._header()  # no header (killed before it was written): start the rows afresh
        if not text.endswith("\n"):
            text = text[: text.rfind("\n") + 1]  # drop the half-written last line of a killed sweep
        reader = csv.reader(io.StringIO(text))
        next(reader)
        for line, fields in enumerate(reader, start=2):
            if len(fields) != len(self.columns):
                raise StoreError(
                    f"{path} line {line}: {len(fields)} fields "
                    f"where the sweep has {len(self.columns)} columns "
                    "(the file was edited or damaged; resume into a fresh --out)"
                )
            try:
                row = {
                    name: _parse(v, kind)
                    for (name, kind), v in zip(self.columns.items(), fields, strict=True)
                }
            except ValueError as exc:
                raise StoreError(f"{path} line {line}: {exc} (the file was edited or damaged)") from None
            if row["sample"] in self.rows:
                raise StoreError(f"{path} line {line}: sample {row['sample']} appears twice")
            self.rows[row["sample"]] = row
        write_file(path, text.encode())

    # -- writing -------------------------------------------------------------------------------------------

    def append(self, row: Mapping[str, Any]) -> None:
        """Record one finished sample: appended to ``results.csv`` and flushed to disk at once."""
        unknown = set(row) - set(self.columns)
        if unknown:
            raise KeyError(f"row has columns the sweep does not declare: {sorted(unknown)}")
        fields = [_format(row.get(name), kind) for name, kind in self.columns.items()]
        # the row as it reads back from the file: a resumed sweep holds exactly the same values
        full = {name: _parse(v, kind) for (name, kind), v in zip(self.columns.items(), fields, strict=True)}
        if self._fh is None:
            self._fh = (self.out_dir / CSV_FILE).open("a", encoding="utf-8", newline="")
        csv.writer(self._fh, lineterminator="\n").writerow(fields)
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self.rows[full["sample"]] = full

    def close(self) -> None:
        """Close the append handle (the rows written so far stay)."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def sorted_rows(self) -> list[dict[str, Any]]:
        """Every recorded row, by sample index."""
        return [self.rows[i] for i in sorted(self.rows)]

    def finalise(self) -> None:
        """Rewrite ``results.csv`` sorted and write ``results.parquet`` (both atomically)."""
        self.close()
        rows = self.sorted_rows()
        buf = io.StringIO()
        buf.write(self._header())
        writer = csv.writer(buf, lineterminator="\n")
        for row in rows:
            writer.writerow(_format(row[n], kind) for n, kind in self.columns.items())
        write_file(self.out_dir / CSV_FILE, buf.getvalue().encode())
        sink = pa.BufferOutputStream()
        pq.write_table(to_table(rows, self.columns), sink)
        write_file(self.out_dir / PARQUET_FILE, sink.getvalue().to_pybytes())


_ARROW = {"int": pa.int64(), "float": pa.float64(), "bool": pa.bool_(), "str": pa.string()}


def to_table(rows: Iterable[Mapping[str, Any]], columns: Mapping[str, str]) -> pa.Table:
    """Return the rows as an Arrow table with one typed column per declared column."""
    rows = list(rows)
    schema = pa.schema([(name, _ARROW[kind]) for name, kind in columns.items()])
    return pa.table({name: [r.get(name) for r in rows] for name in columns}, schema=schema)


def read_rows(path: Path | str) -> list[dict[str, Any]]:
    """Rows of a ``results.parquet`` file as dicts (for analysis and tests)."""
    return pq.read_table(path).to_pylist()


def missing(indices: Sequence[int], store: ResultsStore) -> list[int]:
    """Return the sample indices of ``indices`` that have no row yet."""
    return [i for i in indices if i not in store.rows]
