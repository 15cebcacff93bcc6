"""The documentation: the site builds without a warning.

The site (Sphinx, myst-parser, numpydoc, the PyData theme; ``docs/conf.py``) is built from a copy of ``docs/``
with warnings as errors, so a docstring that does not render, a cross-reference into ``pam_axis`` that does
not resolve or a link to a missing page fails here.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DOCS = REPO / "docs"


def _packages() -> list[str]:
    """Every package of the distribution (tests/test_packaging.py checks that pyproject.toml has them all)."""
    listed = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["setuptools"]
    return listed["packages"]


@pytest.mark.slow
def test_the_site_builds_without_a_warning(tmp_path):
    """``sphinx-build -W`` on a copy of docs/ (the source tree stays as it is), API reference included."""
    src, out = tmp_path / "src", tmp_path / "html"
    shutil.copytree(DOCS, src, ignore=shutil.ignore_patterns("_build", "generated"))
    cmd = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", str(src), str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-20000:]
    for page in ("index", "cli", "results", "api"):
        assert (out / f"{page}.html").is_file(), page
    # the API reference covers every first-level package, found by docs/conf.py itself
    for name in _packages():
        if name.count(".") <= 1 and name != "pam_axis.mjcf":
            assert (out / "api" / "generated" / f"{name}.html").is_file(), name
