"""Packaging: one import namespace, every subpackage shipped, a light CLI, no clash with python-control."""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from packaging.version import Version

REPO = Path(__file__).resolve().parents[2]


def _pyproject() -> dict:
    return tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))


#: The repository's code folders and their namespaces, as pyproject maps them (mjcf/ is data only).
FOLDERS = {
    folder: namespace
    for namespace, folder in _pyproject()["tool"]["setuptools"]["package-dir"].items()
    if folder != "mjcf"
}


def test_every_package_folder_is_shipped_under_the_namespace():
    packages = set(_pyproject()["tool"]["setuptools"]["packages"])
    found = {"pam_axis", "pam_axis.mjcf"}
    for folder, namespace in FOLDERS.items():
        for init in (REPO / folder).rglob("__init__.py"):
            rel = init.parent.relative_to(REPO / folder)
            found.add(".".join([namespace, *rel.parts]))
    assert found == packages
    # and every top-level code folder is mapped (benchmarks/ is not shipped)
    code_folders = {p.parent.name for p in REPO.glob("*/__init__.py")} - {"pam_axis", "benchmarks", "mjcf"}
    assert code_folders == set(FOLDERS)


def _run_python(code: str, cwd: Path) -> subprocess.CompletedProcess:
    # cwd outside the repository: `python -m` would otherwise put the repo's folders on sys.path.
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize(
    "argv", [["--help"], ["list"], ["identify", "--help"], ["identify", "force", "--help"]]
)
def test_help_and_list_load_no_heavy_dependency(argv, tmp_path):
    code = (
        "import sys\n"
        "from pam_axis.scenarios.cli.main import main\n"
        "try:\n"
        f"    main({argv!r})\n"
        "except SystemExit:\n"
        "    pass\n"
        "heavy = sorted(m for m in ('numba', 'mujoco', 'rerun', 'matplotlib', 'scipy') if m in sys.modules)\n"
        "print('HEAVY', heavy)\n"
    )
    proc = _run_python(code, tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "HEAVY []" in proc.stdout


def test_coexists_with_python_control(tmp_path):
    code = (
        "import control, pam_axis.control\n"
        "from pam_axis.control import ControllerConfig\n"
        "sys_ = control.tf([1.0], [1.0, 1.0])\n"
        "assert abs(control.dcgain(sys_) - 1.0) < 1e-12\n"
        "assert ControllerConfig().horizon == 75\n"
        "assert 'site-packages' in control.__file__ and control.__file__ != pam_axis.control.__file__\n"
        "print('OK')\n"
    )
    proc = _run_python(code, tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "OK" in proc.stdout


def _requirements() -> dict[str, str]:
    """Lower bound of every direct dependency, extras included: {name: version}."""
    project = _pyproject()["project"]
    reqs = [
        *project["dependencies"],
        *(r for extra in project["optional-dependencies"].values() for r in extra),
    ]
    bounds = {}
    for r in reqs:
        m = re.fullmatch(r"([A-Za-z0-9._-]+)>=([0-9.]+)(,<[0-9.]+)?", r)
        assert m, f"{r!r}: every dependency has a lower bound (and at most an upper one)"
        bounds[m.group(1).lower()] = m.group(2)
    return bounds


def test_lowest_constraints_pin_every_declared_lower_bound():
    lines = (REPO / ".ci" / "lowest-constraints.txt").read_text(encoding="utf-8").splitlines()
    pins = dict(line.lower().split("==") for line in lines if line and not line.startswith("#"))
    bounds = _requirements()
    assert set(pins) == set(bounds)
    for name, lower in bounds.items():
        assert Version(pins[name]) == Version(lower), name


def test_supported_pythons_are_the_tested_ones():
    """requires-python, the classifiers and the newest Python that .ci/run tests name the same range."""
    project = _pyproject()["project"]
    lo, hi = re.fullmatch(r">=3\.(\d+),<3\.(\d+)", project["requires-python"]).groups()
    listed = sorted(
        int(c.rsplit(".", 1)[1]) for c in project["classifiers"] if re.search(r"Python :: 3\.\d+$", c)
    )
    assert listed == list(range(int(lo), int(hi)))
    ci = (REPO / ".ci" / "run").read_text(encoding="utf-8")
    assert re.search(r"^NEWEST_PYTHON=3\.(\d+)$", ci, re.M).group(1) == str(int(hi) - 1)
    assert f"Python 3.{lo} to 3.{int(hi) - 1}" in (REPO / "README.md").read_text(encoding="utf-8")
