"""The one validator of declared values.

Plant parameters, scenario keys, sweep variations, controller settings and the trajectory planner all check
a value against its declared :class:`Bounds` here; a dataclass field declares its bounds with
:func:`pam_axis.fields.declare`.

A bad value raises :class:`pam_axis.errors.InputError` (a :class:`ValueError`) with a one-line message that
names the value, shows what was given and the accepted range, e.g.
``plant.carriage_mass_kg = -1.0 is out of range: must be in (0, 500] kg``.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any

from pam_axis.errors import InputError

__all__ = ["Bounds", "check_choice", "check_flag", "check_number", "format_number", "range_text"]


def format_number(x: float) -> str:
    """``x`` as a range shows it: a whole number without a decimal point, else ``{x:g}``."""
    if float(x).is_integer() and abs(x) < 1e15:
        return str(int(x))
    return f"{x:g}"


@dataclass(frozen=True)
class Bounds:
    """The accepted values of one setting: a (half-)open or closed range with its unit, or a set of choices.

    Attributes
    ----------
    lo, hi : float or None
        The range's ends (``None``: unbounded on that side).
    lo_open, hi_open : bool
        Whether an end is excluded.
    unit : str
        The unit shown with the range (``"1"``: dimensionless, not shown).
    choices : tuple of str
        The accepted strings of a choice (then the range is not used).
    note : str
        Shown after the range in parentheses (e.g. the range in another unit).
    """

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    unit: str = ""
    choices: tuple[str, ...] = ()
    note: str = ""

    @property
    def unit_text(self) -> str:
        """`` <unit>``, or nothing for a dimensionless value."""
        return f" {self.unit}" if self.unit and self.unit != "1" else ""

    def contains(self, x: float) -> bool:
        """Whether the number ``x`` lies in the range (a NaN never does)."""
        if x != x:
            return False
        if self.lo is not None and (x < self.lo or (self.lo_open and x == self.lo)):
            return False
        return not (self.hi is not None and (x > self.hi or (self.hi_open and x == self.hi)))

    def text(self) -> str:
        """Describe the accepted values as text (:func:`range_text`)."""
        return range_text(self)


def range_text(bounds: Bounds) -> str:
    """Describe the accepted values as the words after "must be".

    E.g. ``in (0, 500] kg``, ``>= 0 s`` or ``one of 'a', 'b'``.
    """
    if bounds.choices:
        return "one of " + ", ".join(repr(c) for c in bounds.choices)
    lo, hi, unit = bounds.lo, bounds.hi, bounds.unit_text
    if lo is None and hi is None:
        text = f"any finite value{unit}"
    elif hi is None:
        text = (f"> {format_number(lo)}" if bounds.lo_open else f">= {format_number(lo)}") + unit  # type: ignore[arg-type]
    elif lo is None:
        text = (f"< {format_number(hi)}" if bounds.hi_open else f"<= {format_number(hi)}") + unit
    else:
        left = "(" if bounds.lo_open else "["
        right = ")" if bounds.hi_open else "]"
        text = f"in {left}{format_number(lo)}, {format_number(hi)}{right}{unit}"
    return f"{text} ({bounds.note})" if bounds.note else text


def _is_number(value: Any) -> bool:
    """Tell whether ``value`` is a real number, not a bool.

    Numpy scalars are included: they register as :class:`numbers.Real`.
    """
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _accepted(bounds: Bounds, joint: str) -> str:
    """``joint`` and the accepted range, or nothing if any value is accepted."""
    unbounded = bounds.lo is None and bounds.hi is None and not bounds.note
    return "" if unbounded else joint + bounds.text()


def check_number(
    name: str,
    value: Any,
    bounds: Bounds,
    *,
    integer: bool = False,
    whole_floats: bool = False,
    show_unit: bool = False,
    outside: str = "out of range",
    error: type[ValueError] = InputError,
) -> Any:
    """``value`` checked against ``bounds``: a float (an int if ``integer``); ``error`` names it otherwise.

    Parameters
    ----------
    name : str
        The value's name in the message (a file key, ``Class.field``, an argument).
    value
        What was given.
    bounds : Bounds
        The accepted range.
    integer : bool
        Accept integers only.
    whole_floats : bool
        With ``integer``, also accept a float with a whole value (e.g. ``75.0``).
    show_unit : bool
        Show the unit after the value (for names without a unit suffix).
    outside : str
        What an out-of-range value is called (``"outside the workspace"``).
    error : type
        The exception raised: an :class:`~pam_axis.errors.InputError` subclass (or another
        :class:`ValueError`).
    """
    if integer:
        whole = isinstance(value, numbers.Integral) and not isinstance(value, bool)
        if not whole and whole_floats and _is_number(value) and math.isfinite(value) and value == int(value):
            value, whole = int(value), True
        if not whole:
            raise error(f"{name} must be an integer{_accepted(bounds, ' ')}, got {value!r}")
        x: float | int = int(value)
    else:
        if not _is_number(value):
            raise error(f"{name} must be a number{_accepted(bounds, ' ')}, got {value!r}")
        x = float(value)
        if not math.isfinite(x):
            raise error(f"{name} must be finite{_accepted(bounds, ' and ')}, got {value!r}")
    if not bounds.contains(x):
        unit = bounds.unit if show_unit and bounds.unit != "1" else ""
        shown = f"{x!r} {unit}" if unit else f"{x!r}"
        raise error(f"{name} = {shown} is {outside}: must be {bounds.text()}")
    return x


def check_choice(
    name: str, value: Any, choices: tuple[str, ...], error: type[ValueError] = InputError
) -> str:
    """``value`` if it is one of ``choices``; ``error`` naming it and the choices otherwise."""
    if not isinstance(value, str) or value not in choices:
        raise error(f"{name} = {value!r} is not {range_text(Bounds(choices=choices))}")
    return value


def check_flag(name: str, value: Any, error: type[ValueError] = InputError) -> bool:
    """``value`` if it is a bool; ``error`` naming it otherwise."""
    if not isinstance(value, bool):
        raise error(f"{name} must be true or false, got {value!r}")
    return value
