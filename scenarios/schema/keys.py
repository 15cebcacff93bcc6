"""Declared scenario keys: type, unit and accepted range (:mod:`pam_axis.fields`).

The checks turn a bad value into a one-line :class:`ScenarioError` naming the key and the accepted range.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import field
from typing import Any

from pam_axis.errors import InputError
from pam_axis.fields import FIELD, Style, check_field, check_fields, declare, field_spec
from pam_axis.validation import Bounds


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
    """Declare a scenario key: its default, type (``float int bool str floats``), unit and accepted range.

    A thin form of :func:`pam_axis.fields.declare`; ``workspace`` calls an out-of-range value "outside the
    workspace".
    """
    return declare(
        default,
        kind,
        Bounds(lo, hi, lo_open, hi_open, unit, choices),
        outside="outside the workspace" if workspace else "out of range",
        doc=doc,
    )


#: How scenario keys report a bad value: :class:`ScenarioError`, values normalised (floats, lists as tuples).
SCENARIO_STYLE = Style(error=ScenarioError, strings=True)


def check_value(path: str, value: Any, meta: Mapping[str, Any]) -> Any:
    """Type- and range-check one value against the declaration in ``meta`` (a field's metadata).

    Returns the value normalised (floats as float, lists as tuples).
    """
    spec = field_spec(meta)
    if spec is None:  # pragma: no cover - declaration error
        raise AssertionError(f"{path} is not declared")
    return check_field(path, value, spec, SCENARIO_STYLE)


class Section:
    """Mixin: validate every declared key of a section dataclass on construction."""

    #: The section's name in the file (``trajectory``, ``plant``, ...); used in error messages.
    section = ""

    def __post_init__(self) -> None:
        check_fields(self, self._path(""), SCENARIO_STYLE)
        self._check()

    def _path(self, name: str) -> str:
        return f"{self.section}.{name}" if self.section else name

    def _check(self) -> None:
        """Cross-key checks; overridden where a section has them."""


def optional(meta_field: Any) -> Any:
    """Mark a key declared with :func:`key` as optional (default ``None`` = not given)."""
    spec = dataclasses.replace(meta_field.metadata[FIELD], optional=True)
    return field(default=None, metadata={FIELD: spec})


def table(doc: str) -> Any:
    """Declare a key holding a parameter file's tables (checked where it is read; ``None``: not given)."""
    return declare(None, "table", optional=True, doc=doc)


def check_keys(path: str, table: Any, allowed: list[str]) -> dict[str, Any]:
    """Check that ``table`` is a TOML table holding only ``allowed`` keys; returns it."""
    if not isinstance(table, dict):
        raise ScenarioError(f"{path} must be a table, got {table!r}")
    for k in table:
        if k not in allowed:
            where = f"{path}." if path else ""
            raise ScenarioError(f"unknown key {where}{k}: accepted keys are {', '.join(allowed)}")
    return table
