"""Declared scenario keys: type, unit and accepted range, and the checks that turn a bad value into a
one-line :class:`ScenarioError` naming the key and the accepted range."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import field
from typing import Any

from pam_axis.errors import InputError


class ScenarioError(InputError):
    """A scenario that cannot be run; the message is one line naming the key and the accepted range."""


# ----------------------------------------------------------------------------------------------------------
# Key declarations
# ----------------------------------------------------------------------------------------------------------


def key(
    default: Any,
    kind: str,
    unit: str = "",
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    choices: tuple[str, ...] = (),
    workspace: bool = False,
    doc: str = "",
) -> Any:
    """Declare a scenario key: its default, type (``float int bool str floats``), unit and accepted range."""
    meta = {
        "kind": kind,
        "unit": unit,
        "lo": lo,
        "hi": hi,
        "lo_open": lo_open,
        "hi_open": hi_open,
        "choices": choices,
        "workspace": workspace,
        "doc": doc,
    }
    if isinstance(default, list):
        return field(default=tuple(default), metadata=meta)
    return field(default=default, metadata=meta)


def _fmt(x: float) -> str:
    if float(x).is_integer() and abs(x) < 1e15:
        return str(int(x))
    return f"{x:g}"


def range_text(meta: dict[str, Any]) -> str:
    """The accepted range of a key as text, e.g. ``(0, 500] kg`` or ``one of 'left', 'right'``."""
    if meta["choices"]:
        return "one of " + ", ".join(repr(c) for c in meta["choices"])
    lo, hi = meta["lo"], meta["hi"]
    unit = f" {meta['unit']}" if meta["unit"] else ""
    if lo is None and hi is None:
        return f"any finite value{unit}"
    if hi is None:
        return (f"> {_fmt(lo)}" if meta["lo_open"] else f">= {_fmt(lo)}") + unit
    if lo is None:
        return (f"< {_fmt(hi)}" if meta["hi_open"] else f"<= {_fmt(hi)}") + unit
    left = "(" if meta["lo_open"] else "["
    right = ")" if meta["hi_open"] else "]"
    return f"{left}{_fmt(lo)}, {_fmt(hi)}{right}{unit}"


def in_range(value: float, meta: dict[str, Any]) -> bool:
    lo, hi = meta["lo"], meta["hi"]
    if lo is not None and (value < lo or (meta["lo_open"] and value == lo)):
        return False
    return not (hi is not None and (value > hi or (meta["hi_open"] and value == hi)))


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def check_value(path: str, value: Any, meta: dict[str, Any]) -> Any:
    """Type- and range-check one value; returns it normalised (floats as float, lists as tuples)."""
    kind = meta["kind"]
    if kind == "float":
        if not _is_number(value):
            raise ScenarioError(f"{path} must be a number ({range_text(meta)}), got {value!r}")
        value = float(value)
        if not math.isfinite(value) or not in_range(value, meta):
            what = "outside the workspace" if meta.get("workspace") else "out of range"
            raise ScenarioError(f"{path} = {value!r} is {what}: must be in {range_text(meta)}")
        return value
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(f"{path} must be an integer ({range_text(meta)}), got {value!r}")
        if not in_range(value, meta):
            raise ScenarioError(f"{path} = {value!r} is out of range: must be in {range_text(meta)}")
        return value
    if kind == "bool":
        if not isinstance(value, bool):
            raise ScenarioError(f"{path} must be true or false, got {value!r}")
        return value
    if kind == "str":
        if not isinstance(value, str):
            raise ScenarioError(f"{path} must be a string, got {value!r}")
        if meta["choices"] and value not in meta["choices"]:
            raise ScenarioError(f"{path} = {value!r} is not accepted: must be {range_text(meta)}")
        return value
    if kind == "floats":
        if not isinstance(value, list | tuple) or len(value) == 0:
            raise ScenarioError(f"{path} must be a non-empty list of numbers, got {value!r}")
        return tuple(check_value(f"{path}[{i}]", v, {**meta, "kind": "float"}) for i, v in enumerate(value))
    raise AssertionError(f"unknown key kind {kind!r}")  # pragma: no cover - declaration error


class Section:
    """Mixin: validate every declared key of a section dataclass on construction."""

    #: The section's name in the file (``trajectory``, ``plant``, ...); used in error messages.
    section = ""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            value = getattr(self, f.name)
            if value is None and f.metadata.get("optional"):
                continue
            if "kind" in f.metadata:
                object.__setattr__(self, f.name, check_value(self._path(f.name), value, f.metadata))
        self._check()

    def _path(self, name: str) -> str:
        return f"{self.section}.{name}" if self.section else name

    def _check(self) -> None:
        """Cross-key checks; overridden where a section has them."""


def optional(meta_field: Any) -> Any:
    """Mark a key declared with :func:`key` as optional (default ``None`` = not given)."""
    meta = dict(meta_field.metadata)
    meta["optional"] = True
    return field(default=None, metadata=meta)


def check_keys(path: str, table: Any, allowed: list[str]) -> dict[str, Any]:
    """Check that ``table`` is a TOML table holding only ``allowed`` keys; returns it."""
    if not isinstance(table, dict):
        raise ScenarioError(f"{path} must be a table, got {table!r}")
    for k in table:
        if k not in allowed:
            where = f"{path}." if path else ""
            raise ScenarioError(f"unknown key {where}{k}: accepted keys are {', '.join(allowed)}")
    return table
