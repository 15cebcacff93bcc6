"""The one way a file a user gives is opened: a regular file, of bounded size, UTF-8 where it is text.

Every input file of the commands (a scenario, a sweep spec, a parameter file, a controller model, a recording,
bench data, a replay input) goes through :func:`check_input_file` before its content is read: a directory, a
FIFO (which would block the reader forever), a device or a socket is refused, and so is a file larger than
the bound of its kind, with one line naming the file. :func:`read_input_text` reads it and refuses text that
is not UTF-8; the content checks (TOML depth, columns, ranges) come after.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from pam_axis.errors import InputError, shown

__all__ = ["InputFileError", "check_input_file", "read_input_bytes", "read_input_text"]


class InputFileError(InputError):
    """An input file that cannot be opened as one (missing, not a regular file, too large, not UTF-8)."""


def _name(path: str | os.PathLike[str]) -> str:
    text = os.fspath(path)
    return text if text.isprintable() and len(text) <= 160 else shown(text, 160)


def check_input_file(
    path: str | os.PathLike[str],
    what: str,
    max_bytes: int,
    error: type[InputError] = InputFileError,
) -> Path:
    """Check that ``path`` is a regular file of at most ``max_bytes`` bytes; returns it.

    Parameters
    ----------
    path : str or os.PathLike
        The file as the user gave it.
    what : str
        What it is, for messages (``parameter file``, ``recording``).
    max_bytes : int
        Largest size accepted, bytes.
    error : type of InputError
        The class raised (the caller's own branch of :class:`~pam_axis.errors.InputError`).

    Returns
    -------
    pathlib.Path
        The path.

    Raises
    ------
    InputError
        (``error``) One line naming the file: missing, unreadable, a directory, not a regular file, too large.
    """
    text = os.fspath(path)
    name = _name(text)
    if not text:
        raise error(f"the {what} is an empty name")
    if "\0" in text:
        raise error(f"{name}: contains a NUL character")
    try:
        info = os.stat(text)
    except FileNotFoundError:
        raise error(f"{name}: no such {what} (cannot read it)") from None
    except OSError as exc:
        raise error(f"{name}: cannot read the {what} ({exc.strerror or exc})") from None
    if stat.S_ISDIR(info.st_mode):
        raise error(f"{name}: is a directory, not a {what}")
    if not stat.S_ISREG(info.st_mode):
        kind = "a FIFO" if stat.S_ISFIFO(info.st_mode) else "a device or socket"
        raise error(f"{name}: is {kind}, not a regular file; give the {what} as a file")
    if info.st_size > max_bytes:
        raise error(f"{name}: a {what} of {info.st_size} bytes; at most {max_bytes} are accepted")
    return Path(text)


def read_input_bytes(
    path: str | os.PathLike[str],
    what: str,
    max_bytes: int,
    error: type[InputError] = InputFileError,
) -> bytes:
    """Check the file (:func:`check_input_file`) and read it, at most ``max_bytes`` bytes."""
    checked = check_input_file(path, what, max_bytes, error)
    try:
        fd = os.open(checked, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
        with os.fdopen(fd, "rb") as fh:
            if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):  # replaced since the check
                raise error(f"{_name(path)}: is not a regular file; give the {what} as a file")
            raw = fh.read(max_bytes + 1)
    except OSError as exc:
        raise error(f"{_name(path)}: cannot read the {what} ({exc.strerror or exc})") from None
    if len(raw) > max_bytes:
        raise error(f"{_name(path)}: a {what} of more than {max_bytes} bytes; at most that many are accepted")
    return raw


def read_input_text(
    path: str | os.PathLike[str],
    what: str,
    max_bytes: int,
    error: type[InputError] = InputFileError,
) -> str:
    """Read the file as UTF-8 text (a byte-order mark is accepted); not UTF-8: one line naming the file."""
    raw = read_input_bytes(path, what, max_bytes, error)
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise error(f"{_name(path)}: not UTF-8 text (byte {exc.start}); save the {what} as UTF-8") from None
