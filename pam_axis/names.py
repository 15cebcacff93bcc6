r"""Names that become directory names: a name is a name, never a path.

Scenario and sweep names name their default output directories (``runs/<name>-<time>/``). They must not be
able to climb out of the output root (``x/../../..``), hide (``.x``), carry control characters (``abc\n``) or
exceed what a file system takes.
"""

from __future__ import annotations

import re

from pam_axis.errors import InputError
from pam_axis.limits import MAX_NAME_LENGTH

__all__ = ["NAME_PATTERN", "check_name", "name_rule"]

#: A name: a letter or digit, then letters, digits, ``_`` or ``-``, matched as a whole (``fullmatch``: a
#: trailing newline does not pass, as it would with ``$``).
NAME_PATTERN = re.compile(rf"[A-Za-z0-9][A-Za-z0-9_-]{{0,{MAX_NAME_LENGTH - 1}}}")


def name_rule() -> str:
    """State the rule as the error messages give it."""
    return f"1-{MAX_NAME_LENGTH} letters, digits, '_' or '-', starting with a letter or digit"


def check_name(value: object, key: str = "name") -> str:
    """Return ``value`` if it is a valid name, else raise :class:`ValueError` naming ``key`` and the rule.

    Parameters
    ----------
    value : object
        The candidate (from a file: any type).
    key : str
        How the message names it (``name``, ``sweep name``).

    Returns
    -------
    str
        The name.

    Raises
    ------
    ValueError
        If ``value`` is not a string matching :data:`NAME_PATTERN` as a whole.
    """
    if not isinstance(value, str) or NAME_PATTERN.fullmatch(value) is None:
        shown = repr(value) if len(repr(value)) <= 80 else repr(value)[:77] + "..."
        raise InputError(f"{key} = {shown} is not accepted: must be {name_rule()}")
    return value
