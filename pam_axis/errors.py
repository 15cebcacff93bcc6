"""The exceptions of pam-axis: one base, with one branch for bad input and one for a run that failed.

The command line catches the base once (:func:`pam_axis.scenarios.cli.main.main`) and no command re-wraps an
error: :class:`InputError` is reported as one line on stderr with exit code 2 and nothing written,
:class:`RunError` as one line with exit code 1. Every exception class of the packages derives from exactly one
of them (``tests/shared/test_errors.py`` checks every module), and keeps a built-in base: an
:class:`InputError` is a
:class:`ValueError` (the public classes raise it for bad arguments, so ``except ValueError`` still works), a
:class:`RunError` a :class:`RuntimeError`.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["InputError", "PamAxisError", "RunError", "input_context", "one_line", "shown"]

#: Longest piece of user text (a value, a key, a path) a message quotes, characters.
MAX_SHOWN = 80
#: Longest message the command line prints, characters.
MAX_MESSAGE = 600


class PamAxisError(Exception):
    """Base of every error pam-axis raises on purpose."""


class InputError(PamAxisError, ValueError):
    """Bad user input (a file, a key, a value, an option); the message is one line naming it."""


class RunError(PamAxisError, RuntimeError):
    """A run that could not be completed (the plant diverged, a worker died, the sweep was stopped)."""


@contextmanager
def input_context(prefix: str) -> Iterator[None]:
    """Prefix the message of an :class:`InputError` raised inside the block with ``"prefix: "``.

    The error keeps its type; a message that already starts with ``prefix`` is left as it is.
    """
    try:
        yield
    except InputError as exc:
        if not str(exc).startswith(str(prefix)):
            exc.args = (f"{prefix}: {exc}",)
        raise exc from None


def shown(text: object, limit: int = MAX_SHOWN) -> str:
    """Quote user text for a message: escaped like :func:`repr` (a newline as backslash-n), shortened.

    Parameters
    ----------
    text : object
        The text (or value) as the user gave it.
    limit : int
        Most characters of it that are quoted; a longer text ends in ``...``.

    Returns
    -------
    str
        The quoted text, one line.
    """
    raw = str(text)
    cut = raw if len(raw) <= limit else raw[:limit]
    return repr(cut) + ("..." if len(raw) > limit else "")


def one_line(message: str, limit: int = MAX_MESSAGE) -> str:
    """Make a message one printable line: control characters escaped, at most ``limit`` characters."""
    text = "".join(ch if ch.isprintable() or ch == " " else repr(ch)[1:-1] for ch in str(message).strip())
    return text if len(text) <= limit else f"{text[: limit - 3]}..."
