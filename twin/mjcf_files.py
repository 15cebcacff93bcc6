"""Where the MJCF files are: ``mjcf/`` beside the packages in a checkout, ``twin/mjcf/`` in a wheel."""

from __future__ import annotations

from pathlib import Path

_HERE = Path(__file__).resolve().parent
_CANDIDATES = (_HERE / "mjcf", _HERE.parent / "mjcf")


def mjcf_path(name: str = "linear_axis.xml") -> Path:
    """Path of a shipped MJCF file (``linear_axis.xml`` or ``scene.xml``)."""
    for folder in _CANDIDATES:
        path = folder / name
        if path.is_file():
            return path
    searched = ", ".join(str(c) for c in _CANDIDATES)
    raise FileNotFoundError(f"MJCF file {name!r} not found in {searched}")
