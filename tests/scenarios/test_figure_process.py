"""The run figure drawn by a second process: the same PNG, matplotlib never imported here, the same errors."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from pam_axis.errors import InputError
from pam_axis.scenarios.outputs.figure_process import FigureProcess

DRIVER = """
import json, sys
import numpy as np
from pam_axis.scenarios.outputs.figure_process import FigureProcess
n = 400
t = np.arange(n) * 2e-3
series = {"t_s": t, "z_m": 0.33 * np.sin(2.0 * t) + 1e-3, "z_ref_m": 0.33 * np.sin(2.0 * t),
          "p_mean_pa": np.full(n, 4.1e5), "p_mean_ref_pa": np.full(n, 4e5), "extra": np.zeros(n)}
with FigureProcess() as figures:
    figures.draw(series, sys.argv[1], title="nominal", events=[(0.3, "mass step")])
print(json.dumps({"matplotlib": "matplotlib" in sys.modules}))
from pam_axis.scenarios.outputs.figure import plot_run
plot_run(series, sys.argv[2], title="nominal", events=[(0.3, "mass step")])
"""


def test_the_process_draws_the_same_png_and_this_process_never_imports_matplotlib(tmp_path: Path) -> None:
    drawn, here = tmp_path / "figure.png", tmp_path / "here.png"
    proc = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(DRIVER), str(drawn), str(here)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout.strip().splitlines()[-1]) == {"matplotlib": False}
    assert drawn.read_bytes() == here.read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["figure.png", "here.png"]  # no temporary left


def test_a_bad_series_fails_with_the_error_of_the_drawing_here(tmp_path: Path) -> None:
    with FigureProcess() as figures, pytest.raises(InputError, match="lacks the columns"):
        figures.draw({"t_s": np.arange(5.0)}, tmp_path / "figure.png")
    assert list(tmp_path.iterdir()) == []


def test_the_process_is_stopped_when_the_block_fails() -> None:
    with pytest.raises(KeyboardInterrupt):
        with FigureProcess() as figures:
            proc = figures._proc
            assert proc is not None and proc.poll() is None
            raise KeyboardInterrupt
    assert proc.returncode is not None and figures._proc is None
