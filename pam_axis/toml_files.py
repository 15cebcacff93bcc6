"""Reading the TOML files users give (scenarios, sweep specs, parameter files): one way, one-line errors."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from pam_axis.errors import InputError
from pam_axis.limits import MAX_TOML_DEPTH

__all__ = ["TomlFileError", "load_toml", "loads_toml"]

#: Largest TOML input file accepted, bytes (a scenario or a parameter file is a few kB).
MAX_TOML_BYTES = 1 << 20


class TomlFileError(InputError):
    """A TOML input that cannot be read; the message is one line naming the file."""


def _depth(value: Any, level: int = 0) -> int:
    if isinstance(value, dict):
        return max((_depth(v, level + 1) for v in value.values()), default=level + 1)
    if isinstance(value, list):
        return max((_depth(v, level + 1) for v in value), default=level + 1)
    return level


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
        Bad TOML, or nesting too deep.
    """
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
        Missing, unreadable, too large, not UTF-8, bad TOML or nested too deeply.
    """
    path = Path(path)
    try:
        if path.stat().st_size > MAX_TOML_BYTES:
            raise TomlFileError(f"{path}: a {what} of {path.stat().st_size} bytes; at most {MAX_TOML_BYTES}")
        raw = path.read_bytes()
    except FileNotFoundError:
        raise TomlFileError(f"{path}: no such {what}") from None
    except IsADirectoryError:
        raise TomlFileError(f"{path}: is a directory, not a {what}") from None
    except OSError as exc:
        raise TomlFileError(f"{path}: cannot read the {what} ({exc.strerror or exc})") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise TomlFileError(f"{path}: not UTF-8 text (byte {exc.start}); save the {what} as UTF-8") from None
    return loads_toml(text, str(path))
