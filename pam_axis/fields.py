"""One declaration of a validated field, and the one function that checks a dataclass against it.

A field of the plant parameters, the controller settings, the scenario keys or the identification settings is
declared with :func:`declare`: its default, kind, accepted values (:class:`~pam_axis.validation.Bounds`, with
the unit), documentation, provenance and the file key where it differs from the attribute name. The
declaration is a :class:`FieldSpec` kept in the field's metadata under :data:`FIELD`; :func:`field_spec` reads
it back. :func:`check_fields` checks every declared field of a dataclass instance (in field order) and
:func:`check_field` one value, both raising a one-line error (an :class:`~pam_axis.errors.InputError` unless
the :class:`Style` names another) that names the field (:mod:`pam_axis.validation` writes the messages).

How a family of classes names a bad value and reports it - the exception class, the unit after the value,
whether normalised values are written back, what a list may be - is its :class:`Style`, e.g.::

    @dataclass(frozen=True)
    class Settings:
        window_s: float = declare(0.2, "float", Bounds(0.02, 1.0, unit="s"), doc="window length")
        method: str = declare("fast", "str", Bounds(choices=("fast", "exact")))

        def __post_init__(self) -> None:
            check_fields(self, "Settings.", Style(show_unit=True))
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from pam_axis.errors import InputError
from pam_axis.validation import Bounds, check_choice, check_flag, check_number, format_number, range_text

__all__ = ["FIELD", "KINDS", "FieldSpec", "Style", "check_field", "check_fields", "declare", "field_spec"]

#: The metadata key of a field's declaration.
FIELD = "pam_axis.field"

#: The kinds of value a field may hold: a number, an integer, a flag, a string (one of ``bounds.choices``
#: if any are given), a vector of numbers each in ``bounds``, or a table checked where it is read (a parsed
#: parameter file: not validated here).
KINDS = ("float", "int", "bool", "str", "floats", "table")


@dataclass(frozen=True)
class FieldSpec:
    """The declaration of one validated field.

    Attributes
    ----------
    kind : str
        One of :data:`KINDS`.
    bounds : Bounds
        The accepted range and unit of a number (each number of a vector), or the choices of a string.
    doc : str
        What the field means (listings, parameter files, ``pam-axis params --json``).
    source : str
        Where the default comes from (plant parameters).
    key : str
        The field's key in a file where it differs from the attribute name ("": not in a file, or the same).
    length : int
        The number of values of a ``"floats"`` field (0: any number, at least one).
    optional : bool
        ``None`` is accepted (not given).
    outside : str
        What an out-of-range number is called (``"outside the workspace"``).
    key_range : tuple of float or None
        The closed range a file may ask for, where it is narrower than ``bounds``.
    sweep : int
        Position among the controller variations of a sweep (0: not a sweep variation).
    noun : str
        What a value of the wrong type should have been, in the message (a string's default: ``"a string"``).
    fit_range : tuple of float or None
        The closed range a physical rig's value plausibly lies in, where it is narrower than ``bounds``: what
        an identification searches (``pam-axis identify dynamics``); None: ``bounds``.
    fit_source : str
        Where ``fit_range`` comes from (components' data, the physics of the rig).
    """

    kind: str
    bounds: Bounds = Bounds()  # noqa: RUF009 - frozen, shared safely
    doc: str = ""
    source: str = ""
    key: str = ""
    length: int = 0
    optional: bool = False
    outside: str = "out of range"
    key_range: tuple[float, float] | None = None
    sweep: int = 0
    noun: str = ""
    fit_range: tuple[float, float] | None = None
    fit_source: str = ""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"field kind {self.kind!r} is not one of {', '.join(KINDS)}")
        if self.bounds.choices and self.kind != "str":
            raise ValueError(f"a {self.kind} field cannot have choices {self.bounds.choices!r}")
        if self.fit_range is not None:
            lo, hi = self.fit_range
            if not (lo < hi and self.bounds.contains(lo) and self.bounds.contains(hi)):
                raise ValueError(f"fit range {self.fit_range!r} is not a range inside {self.bounds.text()}")
            if not self.fit_source:
                raise ValueError(f"fit range {self.fit_range!r} without its source")

    @property
    def unit(self) -> str:
        """The field's unit (``"1"``: dimensionless, ``""``: none declared)."""
        return self.bounds.unit

    @property
    def search_range(self) -> tuple[float, float]:
        """The closed range an identification searches: ``fit_range``, else ``bounds`` (inf: open-ended)."""
        if self.fit_range is not None:
            return self.fit_range
        lo = -math.inf if self.bounds.lo is None else float(self.bounds.lo)
        hi = math.inf if self.bounds.hi is None else float(self.bounds.hi)
        return lo, hi

    @property
    def file_bounds(self) -> Bounds:
        """The values a file may ask for: ``bounds``, closed to ``key_range`` where one is declared."""
        if self.key_range is None:
            return self.bounds
        lo, hi = self.key_range
        return dataclasses.replace(self.bounds, lo=lo, hi=hi, lo_open=False, hi_open=False)


@dataclass(frozen=True)
class Style:
    """How one family of classes reports a bad value.

    Attributes
    ----------
    error : type
        The exception raised (an :class:`~pam_axis.errors.InputError`, or another :class:`ValueError`).
    show_unit : bool
        Show the unit after an out-of-range value (for names without a unit suffix).
    store : bool
        Write the normalised values back (floats as float, vectors as tuples); otherwise keep what was given.
    strings : bool
        A ``"str"`` field with choices must first be a string (``must be a string``); otherwise a value that
        is not one of the choices is refused as such.
    sequences : tuple of type
        What a vector may be given as (the message calls it a list if lists are accepted, else a tuple).
    whole_floats : bool
        An integer field also accepts a float with a whole value (``75.0``), as an int.
    accepted : bool
        Report an out-of-range number as ``<name> = <value> is out of range: accepted <range>``, the range
        written ``[lo, hi] unit`` (integers ``lo..hi``), and check the range before finiteness.
    """

    error: type[ValueError] = InputError
    show_unit: bool = False
    store: bool = True
    strings: bool = False
    sequences: tuple[type, ...] = (list, tuple)
    whole_floats: bool = False
    accepted: bool = False


def declare(
    default: Any,
    kind: str,
    bounds: Bounds = Bounds(),  # noqa: B008 - frozen, shared safely
    *,
    doc: str = "",
    source: str = "",
    key: str = "",
    length: int = 0,
    optional: bool = False,
    outside: str = "out of range",
    key_range: tuple[float, float] | None = None,
    sweep: int = 0,
    noun: str = "",
    fit_range: tuple[float, float] | None = None,
    fit_source: str = "",
) -> Any:
    """Declare a validated dataclass field (the arguments are those of :class:`FieldSpec`).

    Parameters
    ----------
    default : Any
        The default value (a list is kept as a tuple).
    kind : str
        One of :data:`KINDS`.
    bounds : Bounds, optional
        The accepted values and their unit.
    doc, source, key, length, optional, outside, key_range, sweep, noun, fit_range, fit_source
        See :class:`FieldSpec`.

    Returns
    -------
    dataclasses.Field
        The field, its :class:`FieldSpec` in the metadata under :data:`FIELD`.
    """
    spec = FieldSpec(
        kind,
        bounds,
        doc,
        source,
        key,
        length,
        optional,
        outside,
        key_range,
        sweep,
        noun,
        fit_range,
        fit_source,
    )
    if isinstance(default, list):
        default = tuple(default)
    return dataclasses.field(default=default, metadata={FIELD: spec})


def field_spec(f: dataclasses.Field[Any] | Mapping[str, Any]) -> FieldSpec | None:
    """Return the declaration of a field (or of a field's metadata), ``None`` if it has none."""
    meta = f.metadata if isinstance(f, dataclasses.Field) else f
    return meta.get(FIELD)


def check_fields(obj: Any, prefix: str, style: Style) -> None:
    """Check every declared field of the dataclass instance ``obj``, in field order.

    Parameters
    ----------
    obj
        A dataclass instance (frozen or not); fields without a declaration (nested dataclasses) are skipped.
    prefix : str
        Put before the field name in messages (``"Mechanics."``, ``"trajectory."``, ``""``).
    style : Style
        How a bad value is reported, and whether normalised values are written back.

    Raises
    ------
    ValueError
        ``style.error``, naming the first bad field.
    """
    for f in dataclasses.fields(obj):
        spec = field_spec(f)
        if spec is None:
            continue
        value = check_field(prefix + f.name, getattr(obj, f.name), spec, style)
        if style.store:
            object.__setattr__(obj, f.name, value)


def check_field(name: str, value: Any, spec: FieldSpec, style: Style = Style()) -> Any:
    """Return ``value`` checked against its declaration (normalised); ``style.error`` naming it otherwise.

    Parameters
    ----------
    name : str
        The value's name in the message.
    value
        What was given.
    spec : FieldSpec
        The declaration.
    style : Style, optional
        How a bad value is reported.
    """
    if value is None and spec.optional:
        return None
    kind, bounds, error = spec.kind, spec.bounds, style.error
    if kind == "table":
        return value
    if kind == "bool":
        return check_flag(name, value, error=error)
    if kind == "str":
        if (style.strings or not bounds.choices) and not isinstance(value, str):
            raise error(f"{name} must be {spec.noun or 'a string'}, got {value!r}")
        return check_choice(name, value, bounds.choices, error=error) if bounds.choices else value
    if kind == "floats":
        if spec.length:
            n = spec.length
            if isinstance(value, str) or not hasattr(value, "__len__") or len(value) != n:
                raise error(f"{name} = {value!r} must be {n} numbers, each {bounds.text()}")
        elif not isinstance(value, style.sequences) or len(value) == 0:
            container = "list" if list in style.sequences else "tuple"
            raise error(f"{name} must be a non-empty {container} of numbers, got {value!r}")
        return tuple(_number(f"{name}[{i}]", v, spec, style, False) for i, v in enumerate(value))
    return _number(name, value, spec, style, kind == "int")


def _number(name: str, value: Any, spec: FieldSpec, style: Style, integer: bool) -> Any:
    if not style.accepted:
        return check_number(
            name,
            value,
            spec.bounds,
            integer=integer,
            whole_floats=style.whole_floats,
            show_unit=style.show_unit,
            outside=spec.outside,
            error=style.error,
        )
    whole = isinstance(value, numbers.Integral) and not isinstance(value, bool)
    if not (whole if integer else isinstance(value, numbers.Real) and not isinstance(value, bool)):
        check_number(name, value, spec.bounds, integer=integer, error=style.error)
    if not spec.bounds.contains(value):
        accepted = _accepted_text(spec.bounds, integer)
        raise style.error(f"{name} = {value!r} is {spec.outside}: accepted {accepted}")
    return value


def _short(x: float) -> str:
    """``x`` as in a range: plain (``0.004``, ``10``), or ``1e5`` / ``1e-7`` when very large or small."""
    if x != 0.0 and (abs(x) >= 1e5 or abs(x) < 1e-4):
        mantissa, exponent = f"{x:e}".split("e")
        return f"{mantissa.rstrip('0').rstrip('.')}e{int(exponent)}"
    return format_number(x)


def _accepted_text(bounds: Bounds, integer: bool) -> str:
    """Write the range as ``[lo, hi] unit`` (``lo..hi`` for integers); :func:`range_text` if unbounded."""
    lo, hi = bounds.lo, bounds.hi
    if lo is None or hi is None or bounds.choices:
        return range_text(bounds)
    if integer:
        return f"{format_number(lo)}..{format_number(hi)}{bounds.unit_text}"
    left = "(" if bounds.lo_open else "["
    right = ")" if bounds.hi_open else "]"
    return f"{left}{_short(lo)}, {_short(hi)}{right}{bounds.unit_text}"
