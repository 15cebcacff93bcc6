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

Every parameter-file text is written here: :func:`dump_parameters` (``pam-axis params --toml`` and the
``identified.toml`` of every ``identify`` command, whose sources are :func:`identified_source`) through the
one formatter :func:`format_tables`; :func:`table_lines` embeds parameter tables in a resolved
``scenario.toml``.

The validated content of a file is kept as plain *tables* (``{"valve": {"sonic_conductance": 2.42e-8}}``,
lists as tuples): that is what a scenario embeds in its resolved ``scenario.toml`` and what
:func:`apply_tables` puts on top of a parameter set.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from pam_axis.errors import InputError
from pam_axis.fields import FieldSpec, Style, check_field, field_spec
from pam_axis.twin.params import (
    Friction,
    Mechanics,
    Muscle,
    PlantParameters,
    Sensors,
    Simulation,
    Supply,
    Valve,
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
_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


class ParameterFileError(InputError):
    """A parameter file that cannot be used; the message is one line naming the file and ``table.key``."""


# ----------------------------------------------------------------------------------------------------------
# Fields
# ----------------------------------------------------------------------------------------------------------


def _fields(table: str) -> dict[str, dataclasses.Field]:
    return {f.name: f for f in dataclasses.fields(TABLES[table])}


def numeric_keys() -> list[str]:
    """Every scalar numeric ``table.key`` of the parameter set (what an identification may fit).

    Keys whose default is a number; an optional key that is not given by default
    (``valve.vent_sonic_conductance``, ...) is not among them.
    """
    out = []
    for table, cls in TABLES.items():
        for f in dataclasses.fields(cls):
            if isinstance(f.default, float):
                out.append(f"{table}.{f.name}")
    return out


def field_meta(path: str) -> FieldSpec:
    """Return the declaration (unit, source, range) of ``table.key``; :class:`KeyError` if none."""
    table, _, name = path.partition(".")
    if table not in TABLES or name not in _fields(table):
        raise KeyError(path)
    return _spec(_fields(table)[name])


def _spec(f: dataclasses.Field) -> FieldSpec:
    spec = field_spec(f)
    if spec is None:  # pragma: no cover - every parameter field is declared (tests/shared/test_fields.py)
        raise KeyError(f.name)
    return spec


def get_value(params: PlantParameters, path: str) -> Any:
    """Return the value of ``table.key`` in a parameter set."""
    table, _, name = path.partition(".")
    return getattr(getattr(params, table), name)


# ----------------------------------------------------------------------------------------------------------
# Validation
# ----------------------------------------------------------------------------------------------------------


def _check_entry(table: str, name: str, value: Any, f: dataclasses.Field) -> Any:
    """Type- and range-check one value of the file; returns it normalised (float, tuple of floats, or str).

    An optional key (``None``: not given) is given in a file by leaving it out: TOML has no ``None``.
    """
    path = f"{table}.{name}"
    spec = _spec(f)
    if spec.kind == "str":
        return check_field(path, value, spec, Style(strings=True))
    if isinstance(f.default, tuple):
        if not isinstance(value, list) or not value:
            n = len(f.default)
            raise InputError(f"{path} must be a list of {n} numbers ({spec.unit}), got {value!r}")
        for i, v in enumerate(value):
            check_number(f"{path}[{i}]", v, Bounds())
        return tuple(float(v) for v in value)
    return float(check_number(path, value, spec.bounds, show_unit=True))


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
    """Return the values of ``params`` as tables: every field, or only the ``table.key`` paths in ``keys``.

    An optional field that is not given (``None``) is left out: a file says "not given" by omitting the key.
    """
    wanted = None if keys is None else set(keys)
    out: Tables = {}
    for table in TABLES:
        obj = getattr(params, table)
        for f in dataclasses.fields(obj):
            if wanted is not None and f"{table}.{f.name}" not in wanted:
                continue
            if getattr(obj, f.name) is None:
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
            raise InputError(f"cannot write a non-finite value {value!r} to TOML")
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} to TOML")


#: A value of a parameter file with its comment (one line, ``""`` for none).
Entry = tuple[Any, str]


def _table_block(name: str, entries: Mapping[str, Entry], comment: str = "") -> list[str]:
    """``[name]``, an optional comment line, then ``key = value  # comment`` per entry."""
    if not all(_BARE_KEY.match(part) for part in name.split(".")):
        raise InputError(f"table name {name!r} is not a (dotted) bare TOML key")
    lines = [f"[{name}]"]
    if comment:
        lines.append(f"# {_one_line(comment, name)}")
    for key, (value, note) in entries.items():
        if not _BARE_KEY.match(key):
            raise InputError(f"key {name}.{key!r} is not a bare TOML key")
        text = f"{key} = {toml_value(value)}"
        lines.append(f"{text}  # {_one_line(note, f'{name}.{key}')}" if note else text)
    return lines


def _one_line(comment: str, where: str) -> str:
    if "\n" in comment or "\r" in comment:
        raise InputError(f"comment of {where} spans lines")
    return comment


def format_tables(
    tables: Mapping[str, Mapping[str, Entry]],
    *,
    header: str = "",
    table_comments: Mapping[str, str] | None = None,
) -> str:
    """Return the TOML text of a parameter file: the one formatter every parameter file goes through.

    Parameters
    ----------
    tables : Mapping[str, Mapping[str, Entry]]
        Table -> key -> (value, comment), written in the given order; values by :func:`toml_value`
        (floats exactly), comments after ``#`` on the value's line (``""`` for none).
    header : str, optional
        Comment lines at the top of the file (``"# "`` is added).
    table_comments : Mapping[str, str], optional
        A comment line put under a table's header.

    Raises
    ------
    ValueError
        A name that is not a bare TOML key, a comment of several lines, a non-finite value.
    """
    table_comments = table_comments or {}
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    for table, entries in tables.items():
        if lines:
            lines.append("")
        lines += _table_block(table, entries, table_comments.get(table, ""))
    return "\n".join(lines) + "\n"


def table_lines(tables: Mapping[str, Mapping[str, Any]], prefix: str = "") -> list[str]:
    """TOML lines of parameter tables (``[prefix.table]`` headers), without comments, each after a blank line.

    For a parameter set embedded in another file (a resolved ``scenario.toml``).
    """
    lines: list[str] = []
    for table in TABLES:
        entries = tables.get(table)
        if entries:
            lines += ["", *_table_block(f"{prefix}{table}", {k: (v, "") for k, v in entries.items()})]
    return lines


HEADER = (
    "pam-axis plant parameters: one table per parameter class, SI units.\n"
    "A file may give only some keys: those override the defaults, every other value is kept."
)


def identified_source(
    files: Sequence[str | Path], date: str, std_error: float | Sequence[float] | None = None
) -> str:
    """Return the source of an identified value: ``identified from <files>, <date>, +-<standard error>``.

    ``files`` as they should be named (joined by `` + ``); the standard error (3 significant digits, a list
    for a tuple field) is left out where ``std_error`` is None.
    """
    text = f"identified from {' + '.join(str(f) for f in files)}, {date}"
    if std_error is None:
        return text
    if isinstance(std_error, int | float):
        return f"{text}, +-{_se(float(std_error))}"
    return f"{text}, +-[{', '.join(_se(float(x)) for x in std_error)}]"


def _se(x: float) -> str:
    return f"{x:.3g}" if math.isfinite(x) else "inf"


def dump_parameters(
    params: PlantParameters,
    *,
    keys: Iterable[str] | None = None,
    sources: Mapping[str, str] | None = None,
    header: str = "",
) -> str:
    """Write a parameter file of ``params`` (through :func:`format_tables`).

    Every field (or the ``table.key`` paths in ``keys``), in the order of the parameter classes, each with a
    comment ``<unit>; <source> (<description>)``; ``sources`` replaces the declared source of some paths (an
    identified value says where it comes from: :func:`identified_source`). The file starts with
    ``HEADER`` and ``header``; each table with the first line of its class's description.
    """
    sources = dict(sources or {})
    entries: dict[str, dict[str, Entry]] = {}
    for table, values in tables_of(params, keys).items():
        fields = _fields(table)
        for name, value in values.items():
            spec = _spec(fields[name])
            unit = spec.unit or "-"
            source = sources.get(f"{table}.{name}", spec.source)
            comment = " ".join(f"{unit}; {source}".splitlines())
            if spec.doc:
                comment += f" ({spec.doc})"
            entries.setdefault(table, {})[name] = (value, comment)
    docs = {t: (cls.__doc__ or "").strip().splitlines()[0] for t, cls in TABLES.items() if cls.__doc__}
    return format_tables(entries, header=f"{HEADER}\n{header}" if header else HEADER, table_comments=docs)


def describe_key(path: str) -> str:
    """``table.key [unit], accepted <range>`` (for listings and error messages)."""
    spec = field_meta(path)
    return f"{path} [{spec.unit}], accepted {spec.bounds.text()}"
