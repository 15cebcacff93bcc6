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

HEAVY = ("numba", "mujoco", "rerun", "matplotlib", "scipy", "tqdm")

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
    assert {"numba", "mujoco"} <= loaded  # it did simulate
    assert "matplotlib" not in loaded  # figure.png is drawn by the figure process (FigureProcess)
    assert "rerun" not in loaded
    assert "tqdm" not in loaded  # its output is not a terminal: no progress bar, and tqdm is not imported
    assert (tmp_path / "r" / "figure.png").is_file()


#: A recording with its pressures in bar (the rig example's first rows, p / 1e5).
_BAR_RECORDING = "t_s,valve_left_v,valve_right_v,z_m,p_left_pa,p_right_pa\n" + "".join(
    f"{0.002 * k:.3f},5.5,4.5,0.0,{4.0 + 0.01 * k:.2f},{4.0 - 0.01 * k:.2f}\n" for k in range(50)
)


@pytest.mark.parametrize(
    ("argv", "name", "content", "message"),
    [
        (["sweep", "{file}", "--out", "mc"], "spec.toml", b"not toml at all\n", "not valid TOML"),
        (["sweep", "{file}", "--out", "mc"], "spec.toml", b"\xff\xfe", "UTF-8"),
        (
            ["identify", "dynamics", "{file}", "--out", "fit"],
            "rec.csv",
            _BAR_RECORDING.encode(),
            "looks like bar",
        ),
        (["identify", "force", "{file}", "--out", "fit"], "force.csv", b"a,b\n1,2\n", "missing column"),
        (
            ["replay", "{file}", "--out", "r"],
            "in.csv",
            b"t_s,valve_left_v,valve_right_v\n0,5,5\n",
            "two rows",
        ),
        (
            ["run", "nominal", "--plant", "{file}", "--out", "r"],
            "plant.toml",
            b"[muscle]\nlength = -1\n",
            "length",
        ),
    ],
)
def test_a_refused_input_file_loads_no_heavy_library(
    argv: list[str], name: str, content: bytes, message: str, tmp_path: Path
) -> None:
    """A file the user gives is checked before the simulation's libraries load; nothing is written."""
    given = tmp_path / "given"
    given.mkdir()
    (given / name).write_bytes(content)
    work = tmp_path / "work"
    work.mkdir()
    code, loaded, err = _loaded([a.format(file=given / name) for a in argv], work)
    assert code == 2, err
    assert message in err, err
    assert loaded == set(), f"{argv} loaded {sorted(loaded)} before refusing"
    assert sorted(p.name for p in work.iterdir()) == []
