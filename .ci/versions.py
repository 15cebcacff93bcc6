"""Print the Python and the installed version of every dependency that pyproject.toml declares (CI log)."""

from __future__ import annotations

import platform
import re
import tomllib
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

project = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())["project"]
requirements = [
    *project["dependencies"],
    *(r for extra in project["optional-dependencies"].values() for r in extra),
]
names = sorted({re.match(r"[A-Za-z0-9._-]+", r).group(0) for r in requirements})
installed = []
for name in names:
    try:
        installed.append(f"{name} {version(name)}")
    except PackageNotFoundError:
        installed.append(f"{name} -")
print(f"Python {platform.python_version()}: " + ", ".join(installed))
