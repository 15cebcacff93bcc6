"""Reading the TOML files users give (scenarios, sweep specs, parameter files): one way, one-line errors."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path
from typing import Any

from pam_axis.errors import InputError
from pam_axis.input_files import read_input_text
from pam_axis.limits import MAX_TOML_DEPTH

__all__ = ["TomlFileError", "load_toml", "loads_toml"]

#: Largest TOML input file accepted, bytes (a scenario or a parameter file is a few kB).
MAX_TOML_BYTES = 1 << 20


class TomlFileError(InputError):
    """A TOML input that cannot be read; the message is one line naming the file."""


def _depth(value: Any, limit: int = MAX_TOML_DEPTH) -> int:
    """Nesting depth of parsed TOML, counted without recursion and only up to ``limit + 1``."""
    deepest, stack = 0, [(value, 0)]
    while stack:
        item, level = stack.pop()
        children = item.values() if isinstance(item, dict) else item if isinstance(item, list) else None
        if children is None:
            continue
        deepest = max(deepest, level + 1)
        if deepest > limit:
            return deepest
        stack.extend((child, level + 1) for child in children)
    return deepest


#: A dotted key of more parts than this is refused before parsing (the TOML parser takes time quadratic in
#: the number of parts: 20,000 take 16 s). Possessive, and started only where a bare key can start, so that
#: the search stays linear in the text.
_MAX_KEY_PARTS = 4 * MAX_TOML_DEPTH
_LONG_DOTTED_KEY = re.compile(
    r"""(?<![A-Za-z0-9_-])(?:(?:[A-Za-z0-9_-]++|"[^"\n]*+"|'[^'\n]*+')[ \t]*+\.[ \t]*+)"""
    + f"{{{_MAX_KEY_PARTS}}}"
)


def loads_toml(text: str, source: str) -> dict[str, Any]:
    """Parse TOML text; refuse bad syntax and nesting deeper than :data:`~pam_axis.limits.MAX_TOML_DEPTH`.

    Parameters
    ----------
    text : str
        The file's text.
    source : str
        How messages name it (the path).

    Returns
    -------
    dict
        The parsed tables.

    Raises
    ------
    TomlFileError
        Bad TOML, a dotted key of too many parts, or nesting too deep.
    """
    if _LONG_DOTTED_KEY.search(text):
        raise TomlFileError(
            f"{source}: more than {_MAX_KEY_PARTS} dot-separated parts in a row "
            "(a dotted key that long is refused before parsing)"
        )
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise TomlFileError(f"{source}: not valid TOML: {exc}") from None
    except RecursionError:
        raise TomlFileError(f"{source}: nested too deeply (at most {MAX_TOML_DEPTH} levels)") from None
    if _depth(data) > MAX_TOML_DEPTH:
        raise TomlFileError(f"{source}: nested too deeply (at most {MAX_TOML_DEPTH} levels)")
    return data


def load_toml(path: str | Path, what: str = "file") -> dict[str, Any]:
    """Read and parse a TOML file given by a user.

    Parameters
    ----------
    path : str or Path
        The file.
    what : str
        What it is, for messages (``scenario file``, ``sweep spec``).

    Returns
    -------
    dict
        The parsed tables.

    Raises
    ------
    TomlFileError
        Missing, unreadable, not a regular file (:func:`pam_axis.input_files.check_input_file`), too large,
        not UTF-8, bad TOML, a dotted key of too many parts or nested too deeply.
    """
    text = read_input_text(path, what, MAX_TOML_BYTES, TomlFileError)
    return loads_toml(text, str(path))
