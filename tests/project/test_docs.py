"""The documentation: the site builds without a warning, and the docstrings document their parameters.

The site (Sphinx, myst-parser, numpydoc, the PyData theme; ``docs/conf.py``) is built from a copy of ``docs/``
with warnings as errors, so a docstring that does not render, a cross-reference into ``pam_axis`` that does
not resolve or a link to a missing page fails here. The docstring checks follow python-control's
``docstrings_test.py``: numpydoc parses each docstring, and its ``Parameters`` section is compared with the
signature.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import pkgutil
import shutil
import subprocess
import sys
import tomllib
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from numpydoc.docscrape import ClassDoc, FunctionDoc

from pam_axis.fields import FIELD

REPO = Path(__file__).resolve().parents[2]
DOCS = REPO / "docs"


def _packages() -> list[str]:
    """Return every package of the distribution (tests/project/test_packaging.py checks pyproject.toml)."""
    listed = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["setuptools"]
    return listed["packages"]


def _modules() -> list[Any]:
    """Import every public module: the packages and their modules, none whose name starts with ``_``."""
    out = []
    for name in _packages():
        package = importlib.import_module(name)
        out.append(package)
        for info in pkgutil.iter_modules(package.__path__, f"{name}."):
            if not info.ispkg and not info.name.rsplit(".", 1)[1].startswith("_"):
                out.append(importlib.import_module(info.name))
    return out


def _doc(obj: Any) -> FunctionDoc | ClassDoc:
    with warnings.catch_warnings():  # numpydoc warns about sections it does not know; the build reports those
        warnings.simplefilter("ignore")
        return ClassDoc(obj) if inspect.isclass(obj) else FunctionDoc(obj)


def _documented(doc: FunctionDoc | ClassDoc, *sections: str) -> set[str]:
    """Names a numpydoc section documents (``a, b : float`` documents both; ``**kwargs`` documents kwargs)."""
    return {n.strip().lstrip("*") for s in sections for p in doc[s] for n in p.name.split(",")}


def _parameters(func: Callable[..., Any]) -> list[str] | None:
    """Name the parameters of ``func`` (a numba kernel: its Python function) but ``self`` / ``cls``."""
    func = getattr(func, "py_func", func)
    try:
        signature = inspect.signature(func)
    except (TypeError, ValueError):  # a builtin without a signature
        return None
    return [n for n in signature.parameters if n not in ("self", "cls")]


def _methods(cls: type) -> Iterator[tuple[str, Callable[..., Any]]]:
    """Yield the public methods a class defines itself (static and class methods included)."""
    for name, member in vars(cls).items():
        if name.startswith("_"):
            continue
        if isinstance(member, staticmethod | classmethod):
            member = member.__func__
        if inspect.isfunction(member):
            yield name, member


def _callables(module: Any) -> Iterator[tuple[str, Any]]:
    """Yield the public functions, classes and methods a module defines, by qualified name."""
    for name, obj in vars(module).items():
        if name.startswith("_") or getattr(obj, "__module__", None) != module.__name__:
            continue
        if inspect.isclass(obj):
            yield f"{module.__name__}.{name}", obj
            for method_name, method in _methods(obj):
                yield f"{module.__name__}.{name}.{method_name}", method
        elif inspect.isfunction(obj) or hasattr(obj, "py_func"):
            yield f"{module.__name__}.{name}", obj


def _public_api() -> Iterator[tuple[str, Any]]:
    """Yield what the packages export (their ``__all__``), each class with its public methods."""
    seen = set()
    for name in _packages():
        package = importlib.import_module(name)
        for export in getattr(package, "__all__", ()):
            obj = getattr(package, export)
            if id(obj) in seen or not callable(obj):
                continue
            seen.add(id(obj))
            yield f"{name}.{export}", obj
            if inspect.isclass(obj):
                for method_name, method in _methods(obj):
                    yield f"{name}.{export}.{method_name}", method


def _problems(qualname: str, obj: Any, *, require_section: bool) -> list[str]:
    """List what is wrong with the Parameters section of ``obj`` against its signature.

    A class is compared with its ``__init__``; its parameters may be documented under ``Parameters`` or, for a
    dataclass whose fields are its parameters, ``Attributes`` or the field's declaration (unit, range, doc).
    A ``Parameters`` section, where there is one, must name every parameter and nothing else; with
    ``require_section`` it must be there when there is a parameter at all.
    """
    if inspect.isclass(obj):
        if "__init__" not in vars(obj) and not hasattr(obj, "__dataclass_fields__"):
            return []
        params = _parameters(obj.__init__)
    else:
        params = _parameters(obj)
    if not params:
        return []
    doc = _doc(obj)
    sections = ("Parameters", "Other Parameters") + (("Attributes",) if inspect.isclass(obj) else ())
    documented = _documented(doc, *sections)
    if dataclasses.is_dataclass(obj):
        # a field declared with its unit and range (pam_axis.fields.declare, through twin.params.param,
        # control.config.setting, scenarios.schema.keys.key) is documented by that declaration:
        # docs/parameters.md, `pam-axis params` and the scenario-file checks print it
        # (tests/project/test_parameters_doc.py)
        documented |= {f.name for f in dataclasses.fields(obj) if FIELD in f.metadata}
    if not documented and not require_section:
        return []
    out = [f"{qualname}: parameter {p!r} is not documented" for p in params if p not in documented]
    named = _documented(doc, "Parameters", "Other Parameters")
    out += [f"{qualname}: documents {n!r}, which is not a parameter" for n in sorted(named - set(params))]
    return out


def test_the_exported_api_documents_every_parameter():
    """Everything a package exports in ``__all__``, and its methods: a Parameters section naming each one."""
    problems = [p for qualname, obj in _public_api() for p in _problems(qualname, obj, require_section=True)]
    assert not problems, "\n".join(problems)


def test_every_parameters_section_matches_the_signature():
    """Every public function, class and method of every module: a Parameters section is whole and current."""
    problems = [
        p
        for module in _modules()
        for qualname, obj in _callables(module)
        for p in _problems(qualname, obj, require_section=False)
    ]
    assert not problems, "\n".join(problems)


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
