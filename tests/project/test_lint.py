"""The tree is ruff clean (lint with the numpydoc ``D`` rules, and formatting), as the standard says."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def _ruff(*args: str) -> subprocess.CompletedProcess:
    ruff = shutil.which("ruff", path=str(Path(sys.executable).parent))
    cmd = [ruff] if ruff else [sys.executable, "-m", "ruff"]
    return subprocess.run([*cmd, *args], cwd=REPO, capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("args", [("check", "--output-format", "concise", "."), ("format", "--check", ".")])
def test_ruff_clean(args):
    proc = _ruff(*args)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
