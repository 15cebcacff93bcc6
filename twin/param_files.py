"""Plant parameter files (TOML): the writer and the validating loader.

A parameter file has one table per parameter dataclass of :mod:`pam_axis.twin.params` (``[mechanics]``,
``[muscle]``, ``[valve]``, ``[supply]``, ``[friction]``, ``[sensors]``, ``[simulation]``), keys = field
names, values SI, each written with a comment giving its unit and source::

    [valve]
    sonic_conductance = 2.42e-08  # m^3/(s Pa); identified from rig.csv, 2026-12-16, +-1.1e-10

A file may be partial: the keys it gives override the defaults (or another base set), every other value is
kept. Loading checks each value exactly like the dataclasses do (:func:`pam_axis.validation.check_number`,
the same declared ranges, then the cross-field checks of the dataclasses); an unknown table or key, a wrong
type or an out-of-range value raises :class:`ParameterFileError` with one line naming the file,
``table.key`` and the accepted range. ``dump_parameters`` -> ``load_parameter_file`` gives an identical
parameter set (floats are written with :func:`repr`, which round-trips exactly).

The validated content of a file is kept as plain *tables* (``{"valve": {"sonic_conductance": 2.42e-8}}``,
lists as tuples): that is what a scenario embeds in its resolved ``scenario.toml`` and what
:func:`apply_tables` puts on top of a parameter set.
"""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from pam_axis.errors import InputError
from pam_axis.twin.params import (
    Friction,
    Mechanics,
    Muscle,
    PlantParameters,
    Sensors,
    Simulation,
    Supply,
    Valve,
    field_bounds,
)
from pam_axis.validation import Bounds, check_number

#: The tables of a parameter file, in the order they are written, and the dataclass each one fills.
TABLES: dict[str, type] = {
    "mechanics": Mechanics,
    "muscle": Muscle,
    "valve": Valve,
    "supply": Supply,
    "friction": Friction,
    "sensors": Sensors,
    "simulation": Simulation,
}

#: Parsed, validated file content: table -> key -> value (float, or tuple of floats).
Tables = dict[str, dict[str, Any]]


class ParameterFileError(InputError):
    """A parameter file that cannot be used; the message is one line naming the file and ``table.key``."""


# ----------------------------------------------------------------------------------------------------------
# Fields
# ----------------------------------------------------------------------------------------------------------


def _fields(table: str) -> dict[str, dataclasses.Field]:
    return {f.name: f for f in dataclasses.fields(TABLES[table])}


def numeric_keys() -> list[str]:
    """Every scalar numeric ``table.key`` of the parameter set (what an identification may fit)."""
    out = []
    for table, cls in TABLES.items():
        for f in dataclasses.fields(cls):
            if isinstance(f.default, float):
                out.append(f"{table}.{f.name}")
    return out


def field_meta(path: str) -> dict[str, Any]:
    """Return the declared metadata (unit, source, range) of ``table.key``; :class:`KeyError` if none."""
    table, _, name = path.partition(".")
    if table not in TABLES or name not in _fields(table):
        raise KeyError(path)
    return dict(_fields(table)[name].metadata)


def get_value(params: PlantParameters, path: str) -> Any:
    """Return the value of ``table.key`` in a parameter set."""
    table, _, name = path.partition(".")
    return getattr(getattr(params, table), name)


# ----------------------------------------------------------------------------------------------------------
# Validation
# ----------------------------------------------------------------------------------------------------------


def _check_entry(table: str, name: str, value: Any, f: dataclasses.Field) -> Any:
    """Type- and range-check one value of the file; returns it normalised (float, or tuple of floats)."""
    path = f"{table}.{name}"
    meta = f.metadata
    if isinstance(f.default, tuple):
        if not isinstance(value, list) or not value:
            raise ValueError(
                f"{path} must be a list of {len(f.default)} numbers ({meta.get('unit', '')}), got {value!r}"
            )
        for i, v in enumerate(value):
            check_number(f"{path}[{i}]", v, Bounds())
        return tuple(float(v) for v in value)
    return float(check_number(path, value, field_bounds(meta), show_unit=True))


def parse_tables(data: Any, source: str) -> Tables:
    """Validate the tables of a parameter file (parsed TOML) and return them normalised.

    Each value is checked like the dataclasses check it, and the result is applied to the defaults so that
    the cross-field checks (workspace inside the end stops, whole sub-steps, ...) run too.

    Raises
    ------
    ParameterFileError
        ``"<source>: <table.key> ..."``: unknown table or key, wrong type, out of range, inconsistent values.
    """
    if not isinstance(data, dict):
        raise ParameterFileError(f"{source}: must be a table of tables ([mechanics], [valve], ...)")
    out: Tables = {}
    for table, entries in data.items():
        if table not in TABLES:
            raise ParameterFileError(
                f"{source}: unknown table [{table}]: accepted tables are {', '.join(TABLES)}"
            )
        if not isinstance(entries, dict):
            raise ParameterFileError(f"{source}: {table} must be a table ([{table}]), got {entries!r}")
        fields = _fields(table)
        clean: dict[str, Any] = {}
        for name, value in entries.items():
            if name not in fields:
                raise ParameterFileError(
                    f"{source}: unknown key {table}.{name}: accepted keys are {', '.join(fields)}"
                )
            try:
                clean[name] = _check_entry(table, name, value, fields[name])
            except (InputError, ValueError) as exc:
                raise ParameterFileError(f"{source}: {exc}") from None
        out[table] = clean
    apply_tables(PlantParameters(), out, source)  # the dataclasses' cross-field checks
    return out


def apply_tables(
    base: PlantParameters, tables: Mapping[str, Mapping[str, Any]], source: str = ""
) -> PlantParameters:
    """Return ``base`` with the values of ``tables`` on top (validated by the dataclasses).

    Raises
    ------
    ParameterFileError
        A combination the dataclasses reject (the message names ``source``).
    """
    try:
        changes = {}
        for table, entries in tables.items():
            if entries:
                changes[table] = dataclasses.replace(getattr(base, table), **dict(entries))
        return dataclasses.replace(base, **changes) if changes else base
    except (TypeError, ValueError) as exc:
        prefix = f"{source}: " if source else ""
        raise ParameterFileError(f"{prefix}{exc}") from None


def read_tables(path: str | Path) -> Tables:
    """Read and validate a parameter file; its tables (see :func:`parse_tables`)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ParameterFileError(f"{path}: cannot read the parameter file ({exc.strerror or exc})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterFileError(f"{path}: not valid TOML: {exc}") from None
    return parse_tables(data, str(path))


def load_parameter_file(path: str | Path, base: PlantParameters | None = None) -> PlantParameters:
    """Load a (possibly partial) parameter file: ``base`` (default the nominal set) with its keys."""
    tables = read_tables(path)
    return apply_tables(PlantParameters() if base is None else base, tables, str(path))


def tables_of(params: PlantParameters, keys: Iterable[str] | None = None) -> Tables:
    """Return the values of ``params`` as tables: every field, or only the ``table.key`` paths in ``keys``."""
    wanted = None if keys is None else set(keys)
    out: Tables = {}
    for table in TABLES:
        obj = getattr(params, table)
        for f in dataclasses.fields(obj):
            if wanted is not None and f"{table}.{f.name}" not in wanted:
                continue
            out.setdefault(table, {})[f.name] = getattr(obj, f.name)
    return out


# ----------------------------------------------------------------------------------------------------------
# Writer
# ----------------------------------------------------------------------------------------------------------


def toml_value(value: Any) -> str:
    """Format a number, string, bool or list as TOML (floats exactly, by :func:`repr`)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"cannot write a non-finite value {value!r} to TOML")
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} to TOML")


def table_lines(tables: Mapping[str, Mapping[str, Any]], prefix: str = "") -> list[str]:
    """TOML lines of parameter tables (``[prefix.table]`` headers), without comments."""
    lines: list[str] = []
    for table in TABLES:
        entries = tables.get(table)
        if not entries:
            continue
        lines += ["", f"[{prefix}{table}]"]
        lines += [f"{k} = {toml_value(v)}" for k, v in entries.items()]
    return lines


HEADER = (
    "# pam-axis plant parameters: one table per parameter class, SI units.\n"
    "# A file may give only some keys: those override the defaults, every other value is kept.\n"
)


def dump_parameters(
    params: PlantParameters,
    *,
    keys: Iterable[str] | None = None,
    sources: Mapping[str, str] | None = None,
    header: str = "",
) -> str:
    """Write a parameter file of ``params``.

    Every field (or the ``table.key`` paths in ``keys``), each with a comment ``# <unit>; <source>``;
    ``sources`` replaces the declared source of some paths (an identified value says where it comes from).
    """
    sources = dict(sources or {})
    tables = tables_of(params, keys)
    lines = [HEADER.rstrip("\n")]
    if header:
        lines += [f"# {line}" if line else "#" for line in header.splitlines()]
    for table in TABLES:
        entries = tables.get(table)
        if not entries:
            continue
        cls = TABLES[table]
        lines += ["", f"[{table}]"]
        if cls.__doc__:
            lines.append(f"# {cls.__doc__.strip().splitlines()[0]}")
        fields = _fields(table)
        for name, value in entries.items():
            meta = fields[name].metadata
            path = f"{table}.{name}"
            unit = meta.get("unit", "") or "-"
            source = sources.get(path, meta.get("source", ""))
            comment = f"{unit}; {source}".replace("\n", " ")
            if meta.get("doc"):
                comment += f" ({meta['doc']})"
            lines.append(f"{name} = {toml_value(value)}  # {comment}")
    return "\n".join(lines) + "\n"


def describe_key(path: str) -> str:
    """``table.key [unit], accepted <range>`` (for listings and error messages)."""
    meta = field_meta(path)
    return f"{path} [{meta.get('unit', '')}], accepted {field_bounds(meta).text()}"
