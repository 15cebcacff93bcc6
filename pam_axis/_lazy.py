"""Lazy re-exports for the packages' ``__init__`` modules, so that importing a package stays cheap."""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any


def lazy_exports(
    package: str, exports: Mapping[str, str]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``__getattr__`` and ``__dir__`` for a package that re-exports ``name -> module`` on first access.

    Parameters
    ----------
    package : str
        The ``__name__`` of the package.
    exports : Mapping[str, str]
        Public name -> module (relative to ``package``) that defines it.

    Returns
    -------
    tuple
        The module-level ``__getattr__`` and ``__dir__`` functions (PEP 562).
    """

    def __getattr__(name: str) -> Any:
        module = exports.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(f"{package}.{module}"), name)

    def __dir__() -> list[str]:
        return sorted(exports)

    return __getattr__, __dir__
