"""Declared scenario keys: type, unit and accepted range.

The checks turn a bad value into a one-line :class:`ScenarioError` naming the key and the accepted range.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import field
from typing import Any

from pam_axis.errors import InputError
from pam_axis.validation import Bounds, check_choice, check_flag, check_number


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


def bounds(meta: Mapping[str, Any]) -> Bounds:
    """Return the accepted values of a key declared with :func:`key`."""
    return Bounds(meta["lo"], meta["hi"], meta["lo_open"], meta["hi_open"], meta["unit"], meta["choices"])


def check_value(path: str, value: Any, meta: Mapping[str, Any]) -> Any:
    """Type- and range-check one value; returns it normalised (floats as float, lists as tuples)."""
    kind = meta["kind"]
    if kind in ("float", "int"):
        outside = "outside the workspace" if meta.get("workspace") else "out of range"
        return check_number(
            path, value, bounds(meta), integer=kind == "int", outside=outside, error=ScenarioError
        )
    if kind == "bool":
        return check_flag(path, value, error=ScenarioError)
    if kind == "str":
        if not isinstance(value, str):
            raise ScenarioError(f"{path} must be a string, got {value!r}")
        if meta["choices"]:
            check_choice(path, value, meta["choices"], error=ScenarioError)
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
