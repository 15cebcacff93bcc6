"""Where the MJCF files are: the ``mjcf/`` folder of the repository, installed as ``pam_axis.mjcf``."""

from __future__ import annotations

from importlib import resources
from pathlib import Path


def mjcf_path(name: str = "linear_axis.xml") -> Path:
    """Path of a shipped MJCF file (``linear_axis.xml`` or ``scene.xml``)."""
    path = Path(str(resources.files("pam_axis.mjcf") / name))
    if not path.is_file():
        raise FileNotFoundError(f"MJCF file {name!r} not found in {path.parent}")
    return path
