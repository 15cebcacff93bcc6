"""Rig recordings: ``pam-axis run --recording`` writes the logger's columns; the reader refuses bad files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pam_axis.scenarios.cli import main as cli
from pam_axis.scenarios.outputs.results import read_timeseries_csv
from pam_axis.scenarios.schema.scenario import load_builtin
from pam_axis.twin.recording import (
    MIN_ROWS,
    RECORDING_COLUMNS,
    RecordingError,
    read_recording,
    recording_bytes,
)


def test_identification_scenario_is_rich() -> None:
    sc = load_builtin("identification")
    tr = sc.trajectory
    strokes = np.abs(np.diff([tr.start_m, *tr.waypoints_m]))
    assert strokes.min() <= 0.01 and strokes.max() >= 0.5  # several sizes, so several peak speeds
    assert min(tr.mean_pressure_waypoints_bar) <= 3.0 and max(tr.mean_pressure_waypoints_bar) >= 5.0
    assert tr.dwell_s > 0.3


def test_run_writes_the_recording_of_what_the_controller_saw(tmp_path: Path, capsys) -> None:
    rec_path = tmp_path / "rec.csv"
    argv = ["run", "identification", "--duration-s", "0.4", "--out", str(tmp_path / "run")]
    assert cli.main([*argv, "--recording", str(rec_path)]) == 0
    assert rec_path.read_text().splitlines()[0] == ",".join(RECORDING_COLUMNS)
    rec = read_recording(rec_path)
    series = read_timeseries_csv(tmp_path / "run" / "timeseries.csv")
    assert len(rec) == len(series["t_s"]) == 200
    assert np.array_equal(rec.valve_left, series["valve_left_v"])  # the commanded voltages
    counts = rec.z / 1e-5
    assert np.allclose(counts, np.round(counts), atol=1e-6)  # the encoder: 10 um counts
    noise = rec.p_left - series["p_left_pa"]
    assert 300.0 < np.std(noise) < 700.0  # 5 mbar rms sensor noise
    # refused before anything runs: an existing recording file
    assert cli.main([*argv[:-1], str(tmp_path / "run2"), "--recording", str(rec_path)]) == 2
    assert "exists" in capsys.readouterr().err
    assert not (tmp_path / "run2").exists()


def _write(path: Path, rows: list[list[float]], header: str = ",".join(RECORDING_COLUMNS)) -> Path:
    path.write_text(header + "\n" + "".join(",".join(str(v) for v in r) + "\n" for r in rows))
    return path


def _rows(n: int = MIN_ROWS) -> list[list[float]]:
    return [[0.002 * i, 5.0, 5.0, 0.0, 4e5, 4e5] for i in range(n)]


@pytest.mark.parametrize(
    ("case", "needle"),
    [
        ("missing column", "missing column(s) p_right_pa"),
        ("nan", "p_left_pa = nan is not finite"),
        ("not increasing", "does not increase"),
        ("off grid", "off the recording's sample grid"),
        ("too few", f"needs at least {MIN_ROWS} rows"),
        ("voltage", "valve_left_v = 12.0 is outside 0..10 V"),
        ("text", "not a number"),
    ],
)
def test_bad_recordings_are_refused(tmp_path: Path, case: str, needle: str) -> None:
    rows = _rows()
    header = ",".join(RECORDING_COLUMNS)
    if case == "missing column":
        header = ",".join(RECORDING_COLUMNS[:-1])
    elif case == "nan":
        rows[7][4] = float("nan")
    elif case == "not increasing":
        rows[9][0] = rows[8][0]
    elif case == "off grid":
        rows[9][0] += 0.0007
    elif case == "too few":
        rows = rows[:10]
    elif case == "voltage":
        rows[3][1] = 12.0
    elif case == "text":
        rows[3][1] = "x"  # type: ignore[call-overload]
    path = _write(tmp_path / "r.csv", rows, header)
    with pytest.raises(RecordingError, match=None) as info:
        read_recording(path)
    assert needle in str(info.value) and "r.csv" in str(info.value)
    assert len(str(info.value).splitlines()) == 1


@pytest.mark.parametrize("suffix", [".csv", ".parquet", ".mat"])
def test_recording_formats_round_trip(tmp_path: Path, suffix: str) -> None:
    rows = np.array(_rows(60), float)
    rows[:, 3] = np.linspace(0.0, 0.01, 60)
    cols = {c: rows[:, i] for i, c in enumerate(RECORDING_COLUMNS)}
    path = tmp_path / f"r{suffix}"
    path.write_bytes(recording_bytes(cols, suffix))
    rec = read_recording(path)
    assert np.array_equal(rec.z, cols["z_m"]) and np.array_equal(rec.t, cols["t_s"])
