"""Packaging: one import namespace, every subpackage shipped, a light command line, no clash with python-control."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
FOLDERS = {"twin": "pam_axis.twin", "control": "pam_axis.control", "scenarios": "pam_axis.scenarios"}


def _pyproject() -> dict:
    return tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))


def test_every_package_folder_is_shipped_under_the_namespace():
    packages = set(_pyproject()["tool"]["setuptools"]["packages"])
    found = {"pam_axis", "pam_axis.mjcf"}
    for folder, namespace in FOLDERS.items():
        for init in (REPO / folder).rglob("__init__.py"):
            rel = init.parent.relative_to(REPO / folder)
            found.add(".".join([namespace, *rel.parts]))
    assert found == packages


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
