"""What produced a result: the versions of pam-axis and of the libraries that shape its numbers."""

from __future__ import annotations

import platform
from functools import cache
from importlib import metadata

__all__ = ["DISTRIBUTIONS", "version_line", "versions"]

#: Distributions whose versions are recorded with every result, by their names on the package index.
DISTRIBUTIONS = ("pam-axis", "mujoco", "numpy", "scipy", "numba", "rerun-sdk")


@cache
def versions() -> dict[str, str]:
    """Versions of Python and of :data:`DISTRIBUTIONS` as installed (``"not installed"`` where absent).

    Returns
    -------
    dict[str, str]
        ``{"python": ..., "pam-axis": ..., "mujoco": ..., ...}``, read from the installed metadata (cheap: no
        library is imported).
    """
    found = {"python": platform.python_version()}
    for name in DISTRIBUTIONS:
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            found[name] = "not installed"
    return found


def version_line() -> str:
    """Format the ``pam-axis --version`` line: ``pam-axis 0.1.0 (Python 3.11.7, mujoco 4.0.1, ...)``."""
    v = dict(versions())
    own = v.pop("pam-axis")
    python = v.pop("python")
    rest = ", ".join(f"{k} {val}" for k, val in v.items())
    return f"pam-axis {own} (Python {python}, {rest})"
