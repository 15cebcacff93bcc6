"""``pam-axis sweep``: bad input fails fast (exit 2, one line, nothing written); a small sweep runs."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pam_axis.scenarios.cli.main import main
from pam_axis.scenarios.sweeps.store import CSV_FILE, PARQUET_FILE, read_rows
from pam_axis.scenarios.sweeps.summary import FIGURE_FILE, SUMMARY_FILE

SHORT_SCENARIO = """
name = "short_move"
[trajectory]
start_m = -0.33
waypoints_m = [-0.1]
dwell_s = 0.6
"""

GOOD = """
name = "cli_grid"
scenario = "short_move.toml"
[grid]
carriage_mass_kg = [18.0, 43.0]
"""


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    (tmp_path / "short_move.toml").write_text(SHORT_SCENARIO)
    return tmp_path


def write_spec(folder: Path, text: str, name: str = "spec.toml") -> Path:
    path = folder / name
    path.write_text(text)
    return path


BAD_SPECS = {
    "unknown variation": ('name = "x"\n[grid]\ncarriage_weight_kg = [18.0]\n', "not a known variation"),
    "negative mass": (
        'name = "x"\n[grid]\ncarriage_mass_kg = [18.0, -4.0]\n',
        "carriage_mass_kg = -4.0 is out of",
    ),
    "empty grid": ('name = "x"\n[grid]\ncarriage_mass_kg = []\n', "grid.carriage_mass_kg is empty"),
    "empty grid table": ('name = "x"\n[grid]\n', "[grid] is empty"),
    "negative drawn mass": (
        'name = "x"\n[monte_carlo]\nsamples = 4\ncarriage_mass_kg = { uniform = [-10.0, 20.0] }\n',
        "carriage_mass_kg = -10.0 is out of range",
    ),
    "unknown scenario": ('name = "x"\nscenario = "no_such"\n[grid]\ncarriage_mass_kg = [18.0]\n', "no_such"),
    "not toml": ("name = \n", "not valid TOML"),
    "bad controller value": (
        'name = "x"\n[grid]\nhorizon_steps = [75, 1]\n',
        "horizon_steps = 1 is out of range",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_SPECS))
def test_bad_specs_exit_2_with_one_line_and_write_nothing(
    case: str, folder: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text, message = BAD_SPECS[case]
    spec = write_spec(folder, text)
    out = folder / "out"
    assert main(["sweep", str(spec), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("pam-axis: error: ") and err.count("\n") == 1, err
    assert message in err
    assert not out.exists()


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--workers", "0"], "--workers = 0 is out of range"),
        (["--scheduler", "tcp://127.0.0.1:1"], "--scheduler needs --engine dask"),
        (["--resume"], "--resume needs --out"),
        (["--duration-s", "-1"], "--duration-s = -1.0 is out of range"),
    ],
)
def test_bad_options_exit_2(
    extra: list[str], message: str, folder: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    spec = write_spec(folder, GOOD)
    assert main(["sweep", str(spec), *extra]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not (folder / "runs").exists()


def test_missing_spec_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sweep", str(tmp_path / "none.toml"), "--out", str(tmp_path / "out")]) == 2
    assert "no such sweep spec" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_small_sweep_end_to_end_and_resume(folder: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = write_spec(folder, GOOD)
    out = folder / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "2"]) == 0
    text = capsys.readouterr().out
    assert "sweep cli_grid: 2 samples (2 run now" in text and "samples/min" in text
    for name in (CSV_FILE, PARQUET_FILE, SUMMARY_FILE, FIGURE_FILE):
        assert (out / name).is_file(), name
    rows = read_rows(out / PARQUET_FILE)
    assert [r["carriage_mass_kg"] for r in rows] == [18.0, 43.0]
    # the same folder again: refused without --resume, nothing changed; with --resume nothing to run
    before = (out / CSV_FILE).read_bytes()
    assert main(["sweep", str(spec), "--out", str(out)]) == 2
    assert "already holds sweep results" in capsys.readouterr().err
    assert (out / CSV_FILE).read_bytes() == before
    assert main(["sweep", str(spec), "--out", str(out), "--resume"]) == 0
    assert "(0 run now" in capsys.readouterr().out
    # a different duration is a different sweep
    assert main(["sweep", str(spec), "--out", str(out), "--resume", "--duration-s", "0.5"]) == 2
    assert "different sweep" in capsys.readouterr().err


def test_unreachable_scheduler_exits_2_and_writes_nothing(
    folder: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from pam_axis.scenarios.engines import dask_cluster as engine_dask

    monkeypatch.setattr(engine_dask, "CONNECT_TIMEOUT_S", 1.0)
    spec = write_spec(folder, GOOD)
    out = folder / "out"
    argv = ["sweep", str(spec), "--out", str(out), "--engine", "dask", "--scheduler", "tcp://127.0.0.1:1"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "cannot start the dask engine on tcp://127.0.0.1:1" in err and err.count("\n") == 1
    assert not out.exists()


def test_a_sweep_killed_with_sigkill_resumes_with_only_the_missing_samples(
    folder: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    eight = GOOD.replace("[18.0, 43.0]", "[18.0, 20.0, 22.0, 25.0, 30.0, 35.0, 40.0, 43.0]")
    spec = write_spec(folder, eight.replace("\n[grid]", "\nduration_s = 0.5\n[grid]"))  # the move only
    out = folder / "out"
    cmd = [
        sys.executable,
        "-m",
        "pam_axis.scenarios.cli.main",
        "sweep",
        str(spec),
        "--out",
        str(out),
        "--workers",
        "1",
    ]
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def complete_rows() -> list[str]:
        """Return the data rows of results.csv that end with a newline (a row being written is not one)."""
        text = (out / CSV_FILE).read_text() if (out / CSV_FILE).exists() else ""
        return text[: text.rfind("\n") + 1].splitlines()[1:]

    try:
        # the kill is triggered by the first finished row, observed in results.csv; seven samples of
        # 0.5 s remain on the one worker, far more than can run between two polls
        deadline = time.monotonic() + 120.0
        while time.monotonic() < deadline and proc.poll() is None and not complete_rows():
            time.sleep(0.01)
        assert proc.poll() is None, "the sweep ended before it could be killed"
        assert complete_rows(), "no row appeared in results.csv within 120 s"
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the sweep, its pool and the forkserver
        proc.wait()
    kept = {int(line.split(",")[0]) for line in complete_rows()}
    assert 1 <= len(kept) < 8 and not (out / SUMMARY_FILE).exists()
    assert main(["sweep", str(spec), "--out", str(out), "--resume"]) == 0
    assert f"sweep cli_grid: 8 samples ({8 - len(kept)} run now" in capsys.readouterr().out
    assert [r["sample"] for r in read_rows(out / PARQUET_FILE)] == list(range(8))
