"""What a command imports: a refused command line loads none of the heavy libraries, a plain run no Rerun.

Each case runs the command line in a fresh interpreter (outside the repository, so that ``python -c`` does
not put the repository's folders on ``sys.path``) and prints the heavy modules it loaded. The time such a
refusal takes is measured by ``benchmarks/command_wall.py``, not here.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

HEAVY = ("numba", "mujoco", "rerun", "matplotlib", "scipy")

DRIVER = """
import sys
from pam_axis.scenarios.cli.main import main
code = main(sys.argv[1:])
print("EXIT", code)
print("HEAVY", " ".join(sorted(m for m in {heavy!r} if m in sys.modules)))
"""


def _loaded(argv: list[str], cwd: Path) -> tuple[int, set[str], str]:
    """Run ``pam-axis ARGV`` in a fresh interpreter: exit code, heavy modules loaded, stderr."""
    proc = subprocess.run(
        [sys.executable, "-c", DRIVER.format(heavy=HEAVY), *argv],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    lines = dict(line.split(" ", 1) if " " in line else (line, "") for line in proc.stdout.splitlines())
    assert "EXIT" in lines, proc.stderr
    return int(lines["EXIT"]), set(lines["HEAVY"].split()), proc.stderr


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["run", "nominal", "--mass-kg", "-1"], "--mass-kg"),
        (["run", "nominal", "--duration-s", "0"], "--duration-s"),
        (["run", "no-such-scenario"], "no-such-scenario"),
        (["run", "nominal", "--save", "a.rrd", "--spawn"], "choose one Rerun sink"),
        (["identify", "dynamics", "rec.csv", "--out", "fit", "--workers", "0"], "--workers"),
        (["identify", "dynamics", "rec.csv", "--out", "fit", "--scheduler", "tcp://x:1"], "--engine dask"),
        (["sweep", "monte_carlo", "--workers", "0", "--out", "mc"], "--workers"),
        (["serve", "nominal", "--mass-kg", "-1", "--listen", "127.0.0.1:0"], "--mass-kg"),
    ],
)
def test_a_refused_command_line_loads_no_heavy_library(argv: list[str], message: str, tmp_path: Path) -> None:
    code, loaded, err = _loaded(argv, tmp_path)
    assert code == 2, err
    assert message in err
    assert loaded == set(), f"{argv} loaded {sorted(loaded)} before refusing"
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_a_plain_run_loads_no_rerun(tmp_path: Path) -> None:
    code, loaded, err = _loaded(["run", "nominal", "--duration-s", "0.2", "--out", "r"], tmp_path)
    assert code == 0, err
    assert {"numba", "mujoco", "matplotlib"} <= loaded  # it did simulate and draw
    assert "rerun" not in loaded
    assert (tmp_path / "r" / "figure.png").is_file()
