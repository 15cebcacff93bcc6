"""The scenario and sweep files shipped with pam-axis, resolvable by name.

``scenarios/builtin/*.toml`` are the built-in scenarios (``pam-axis run nominal``),
``scenarios/builtin/sweeps/*.toml`` the shipped sweep specs (``pam-axis sweep monte_carlo``). They are package
data: the same names work in a checkout and in an installed wheel.
"""

from __future__ import annotations

from importlib import resources
from importlib.resources.abc import Traversable

__all__ = ["scenario_file", "scenario_names", "sweep_file", "sweep_names"]


def _root() -> Traversable:
    return resources.files(__name__)


def _names(folder: Traversable) -> list[str]:
    return sorted(
        p.name[: -len(".toml")] for p in folder.iterdir() if p.is_file() and p.name.endswith(".toml")
    )


def scenario_names() -> list[str]:
    """Names of the built-in scenarios, sorted."""
    return _names(_root())


def sweep_names() -> list[str]:
    """Names of the shipped sweep specs, sorted."""
    return _names(_root() / "sweeps")


def scenario_file(name: str) -> Traversable:
    """Return the file of the built-in scenario ``name`` (check it with :func:`scenario_names` first).

    Parameters
    ----------
    name : str
        The built-in scenario's name.
    """
    return _root() / f"{name}.toml"


def sweep_file(name: str) -> Traversable:
    """Return the file of the shipped sweep spec ``name`` (check it with :func:`sweep_names` first).

    Parameters
    ----------
    name : str
        The shipped spec's name.
    """
    return _root() / "sweeps" / f"{name}.toml"
