"""``identified.toml``: the identified values as a partial plant parameter file.

One table per parameter dataclass (``[muscle]``, ``[valve]``), keys = the dataclass field names, values SI
(in the field's declared unit), each followed by a comment with the unit and the source:
``identified from <files>, <date>, +-<standard error>``. Loading the file is the parameter-file loader's job;
this module only writes.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path

from pam_axis.twin.identification.result import Estimate, FitResult

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")
Value = float | int | str | bool | Sequence[float]


def format_value(value: Value) -> str:
    """Format a TOML value: floats with full (round-trip) precision, lists inline."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"{value!r} cannot go into a parameter file")
        return repr(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return "[" + ", ".join(format_value(float(v)) for v in value) + "]"


def format_partial_toml(tables: Mapping[str, Mapping[str, tuple[Value, str]]], header: str = "") -> str:
    """TOML text of ``{table: {key: (value, comment)}}``, one ``[table]`` per entry, in the given order.

    Parameters
    ----------
    tables : Mapping[str, Mapping[str, tuple[Value, str]]]
        Table name -> key -> (value, comment); comments are single lines (``# `` is added).
    header : str, optional
        Comment lines put at the top of the file.
    """
    lines = [f"# {line}".rstrip() for line in header.splitlines()] if header else []
    for table, entries in tables.items():
        if not _BARE_KEY.match(table):
            raise ValueError(f"table name {table!r} is not a bare TOML key")
        if lines:
            lines.append("")
        lines.append(f"[{table}]")
        for key, (value, comment) in entries.items():
            if not _BARE_KEY.match(key):
                raise ValueError(f"key {table}.{key!r} is not a bare TOML key")
            if "\n" in comment:
                raise ValueError(f"comment of {table}.{key} spans lines")
            text = f"{key} = {format_value(value)}"
            lines.append(f"{text}  # {comment}" if comment else text)
    return "\n".join(lines) + "\n"


def format_number(x: float) -> str:
    """Format a standard error for the comments: 3 significant digits."""
    return "inf" if not math.isfinite(x) else f"{x:.3g}"


def source_text(files: Sequence[Path | str], date: str) -> str:
    """Format ``identified from <files>, <date>``."""
    return f"identified from {' + '.join(str(f) for f in files)}, {date}"


def identified_tables(result: FitResult, date: str) -> dict[str, dict[str, tuple[Value, str]]]:
    """Return the result as ``{table: {key: (value, comment)}}`` for :func:`format_partial_toml`."""
    groups: dict[tuple[str, str], list[Estimate]] = {}
    for e in result.estimates:
        groups.setdefault((e.table, e.key), []).append(e)
    source = source_text(result.files, date)
    tables: dict[str, dict[str, tuple[Value, str]]] = {}
    for (table, key), items in groups.items():
        items.sort(key=lambda e: -1 if e.index is None else e.index)
        unit = items[0].unit
        if all(e.kind == "given" for e in items):
            comment = f"{unit}; {items[0].note}"
        else:
            errors = [format_number(e.std_error) for e in items]
            se = errors[0] if items[0].index is None else "[" + ", ".join(errors) + "]"
            comment = f"{unit}; {source}, +-{se}"
            extra = "; ".join(dict.fromkeys(e.note for e in items if e.note))
            if extra:
                comment += f" ({extra})"
        value: Value = items[0].value if items[0].index is None else [e.value for e in items]
        tables.setdefault(table, {})[key] = (value, comment)
    return tables


def identified_toml(result: FitResult, date: str) -> str:
    """Render the text of ``identified.toml`` for one fit."""
    from pam_axis.provenance import version_line

    header = (
        f"{result.title}: a partial plant parameter file (SI; keys as in the parameter set).\n"
        f"{source_text(result.files, date)}; standard errors after +-, see report.md.\n"
        f"{version_line()}"
    )
    return format_partial_toml(identified_tables(result, date), header=header)
