"""Sphinx configuration of the pam-axis documentation site.

The pages are the Markdown files of ``docs/`` (myst-parser), the API reference is generated from the numpydoc
docstrings of the installed ``pam_axis`` package (autosummary, recursive), the theme is the PyData theme.
Build it with ``sphinx-build -W --keep-going -b html docs docs/_build/html``
(``tests/project/test_docs.py`` does).
"""

from __future__ import annotations

import pkgutil
import tomllib
import types
from pathlib import Path

import pam_axis

project = "pam-axis"
author = "pam-axis contributors"
copyright = "pam-axis contributors, MIT license"
release = version = pam_axis.__version__

extensions = [
    "myst_parser",
    "numpydoc",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
exclude_patterns = ["_build", "_templates", "Thumbs.db", ".DS_Store"]
templates_path = ["_templates"]
root_doc = "index"

# Markdown: headings get anchors (links like equations.md#eq-5), $...$ is math.
myst_enable_extensions = ["dollarmath", "colon_fence"]
myst_heading_anchors = 3

# Every reference must resolve (a broken one is a warning, and the build runs with -W), but those to the
# standard library's and other libraries' objects: the build is offline, they stay plain text.
EXTERNAL = [
    "builtins", "collections", "concurrent", "ctypes", "dataclasses", "enum", "math", "pathlib", "select",
    "socket", "struct", "tomllib", "typing",
    "distributed", "matplotlib", "mujoco", "numpy", "pyarrow", "rerun", "scipy", "tqdm",
]  # fmt: skip
nitpicky = True
nitpick_ignore_regex = [
    (r"py:.*", rf"({'|'.join(EXTERNAL)})(\..*)?"),
    (r"py:func", r"repr"),
    # private objects (a base class such as pam_axis.twin.params._Validated) are not documented
    (r"py:.*", r"pam_axis\.(.*\.)?_[A-Za-z].*"),
]

autosummary_generate = True
autosummary_ignore_module_all = True
# `python -m pam_axis` runs the command line on import: the reference lists the module, never imports it.
autosummary_mock_imports = ["pam_axis.__main__"]
autodoc_typehints = "none"  # the numpydoc Parameters / Returns sections say the types
autodoc_default_options = {"member-order": "bysource"}
numpydoc_show_class_members = False
numpydoc_validation_checks: set[str] = set()

html_theme = "pydata_sphinx_theme"
html_title = "pam-axis"
html_theme_options = {"navigation_depth": 3, "show_toc_level": 2}

#: Subpackages that hold data only (the MJCF files); nothing to document.
DATA_ONLY = {"pam_axis.mjcf"}


def top_level_packages() -> list[str]:
    """``pam_axis`` and its first-level subpackages, as installed.

    Returns
    -------
    list of str
        Module names, ``pam_axis`` first. A subpackage found by ``pkgutil`` in the ``pam_axis`` folder, or
        listed in ``pyproject.toml`` (an editable install maps ``twin/``, ``control/`` ... in by a finder that
        ``pkgutil`` does not see), is taken, so a new subpackage needs no edit here.
    """
    names = {m.name for m in pkgutil.iter_modules(pam_axis.__path__, "pam_axis.") if m.ispkg}
    pyproject = Path(pam_axis.__file__).resolve().parents[1] / "pyproject.toml"
    if pyproject.is_file():
        listed = tomllib.loads(pyproject.read_text(encoding="utf-8"))["tool"]["setuptools"]["packages"]
        names |= {name for name in listed if name.count(".") == 1}
    return ["pam_axis", *sorted(names - DATA_ONLY)]


def _write_api_index() -> None:
    """Write ``api/generated/index.rst``: one recursive autosummary over every top-level package."""
    out = Path(__file__).resolve().parent / "api" / "generated"
    out.mkdir(parents=True, exist_ok=True)
    lines = [
        "Packages",
        "========",
        "",
        ".. autosummary::",
        "   :toctree: .",
        "   :recursive:",
        "",
        *(f"   {name}" for name in top_level_packages()),
        "",
    ]
    text = "\n".join(lines)
    index = out / "index.rst"
    if not index.is_file() or index.read_text(encoding="utf-8") != text:
        index.write_text(text, encoding="utf-8")


_write_api_index()


def _skip_type_aliases(app, what, name, obj, skip, options):
    """Leave type aliases (``Tables = dict[str, ...]``) out: autodoc takes them for classes and fails."""
    if isinstance(obj, types.GenericAlias):
        return True
    return None


def setup(app):
    """Connect the skip rule."""
    app.connect("autodoc-skip-member", _skip_type_aliases)
