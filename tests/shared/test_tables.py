"""Rig file formats: CSV, Parquet and MATLAB ``.mat`` read the same; bad files fail with one line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.io

from pam_axis.scenarios.cli.main import main
from pam_axis.tables import MAX_CSV_FIELD, TableError, read_table, table_bytes

COLUMNS = ("t_s", "valve_left_v", "valve_right_v")


def recording(duration: float = 0.2) -> dict[str, np.ndarray]:
    t = np.arange(0.0, duration + 1e-9, 0.001)
    u_l = 5.0 + 1.5 * np.sin(2 * np.pi * 3 * t)
    return {"t_s": t, "valve_left_v": u_l, "valve_right_v": 10.0 - u_l}


def write(path: Path, columns: dict[str, np.ndarray]) -> Path:
    path.write_bytes(table_bytes(columns, path.suffix))
    return path


@pytest.mark.parametrize("suffix", [".csv", ".parquet", ".mat"])
def test_round_trip_is_exact(suffix, tmp_path):
    data = recording()
    table = read_table(write(tmp_path / f"rec{suffix}", data), COLUMNS)
    assert list(table.columns) == list(COLUMNS)
    for name in COLUMNS:
        np.testing.assert_array_equal(table.columns[name], data[name])


def test_mat_struct_holding_the_columns(tmp_path):
    data = recording()
    path = tmp_path / "rec.mat"
    scipy.io.savemat(path, {"rec": {k: v.reshape(-1, 1) for k, v in data.items()}})
    table = read_table(path, COLUMNS)
    np.testing.assert_array_equal(table.columns["valve_left_v"], data["valve_left_v"])


def test_replay_output_identical_for_the_three_formats(tmp_path, capsys):
    data = recording(0.1)
    outputs = []
    for suffix in (".csv", ".parquet", ".mat"):
        src = write(tmp_path / f"in{suffix}", data)
        out = tmp_path / f"out{suffix.replace('.', '_')}"
        assert main(["replay", str(src), "--out", str(out), "--seed", "3"]) == 0, capsys.readouterr().err
        outputs.append((out / "timeseries.csv").read_bytes())
    assert outputs[0] == outputs[1] == outputs[2]


def _mat_matrix(path: Path) -> Path:
    data = recording()
    scipy.io.savemat(
        path,
        {
            "t_s": np.column_stack([data["t_s"], data["t_s"]]),
            "valve_left_v": data["valve_left_v"],
            "valve_right_v": data["valve_right_v"],
        },
    )
    return path


def _mat_missing(path: Path) -> Path:
    data = recording()
    scipy.io.savemat(path, {"t_s": data["t_s"], "valve_left_v": data["valve_left_v"]})
    return path


def _mat_v73(path: Path) -> Path:
    # A v7.3 file is HDF5 with MATLAB's 128-byte text header in front; the header is what identifies it.
    header = (
        b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Wed Dec 16 05:00:00 2026 HDF5 schema 1.00 ."
    )
    path.write_bytes(header.ljust(128, b" ") + b"\x89HDF\r\n\x1a\n" + bytes(400))
    return path


def _mat_garbage(path: Path) -> Path:
    path.write_bytes(b"not a mat file at all" * 10)
    return path


BAD_MAT = {
    "matrix_not_vector": (_mat_matrix, "variable t_s must be a numeric vector, has shape"),
    "missing_variable": (_mat_missing, "missing variable(s) valve_right_v"),
    "v73": (_mat_v73, "v7.3 (HDF5) .mat files are not supported"),
    "garbage": (_mat_garbage, "not a readable MATLAB .mat file"),
}


@pytest.mark.parametrize("case", sorted(BAD_MAT))
def test_bad_mat_files_exit_2_with_one_line(case, tmp_path, capsys):
    make, message = BAD_MAT[case]
    src = make(tmp_path / "in.mat")
    out = tmp_path / "out"
    assert main(["replay", str(src), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("pam-axis: error: ") and message in err, err
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.mat"]


def test_bad_parquet_and_unknown_suffix(tmp_path):
    bad = tmp_path / "in.parquet"
    bad.write_bytes(b"PAR1 but not really")
    with pytest.raises(TableError, match="not a readable Parquet file"):
        read_table(bad, COLUMNS)
    odd = tmp_path / "in.xlsx"
    odd.write_bytes(b"x")
    with pytest.raises(
        TableError, match=r"unsupported file type '\.xlsx' \(supported: \.csv, \.parquet, \.mat\)"
    ):
        read_table(odd, COLUMNS)
    data = recording()
    data["valve_left_v"] = data["valve_left_v"].astype(str)
    import pyarrow as pa
    import pyarrow.parquet as pq

    text_col = tmp_path / "text.parquet"
    pq.write_table(pa.table(data), text_col)
    with pytest.raises(TableError, match="column valve_left_v has type string, expected numbers"):
        read_table(text_col, COLUMNS)


def test_csv_with_byte_order_mark_and_huge_field(tmp_path):
    bom = tmp_path / "bom.csv"
    bom.write_bytes(b"\xef\xbb\xbf" + table_bytes(recording(), ".csv"))
    assert len(read_table(bom, COLUMNS)) == 201
    huge = tmp_path / "huge.csv"
    huge.write_text("t_s,valve_left_v,valve_right_v\n0,5,5\n1," + "5" * (MAX_CSV_FIELD + 1) + ",5\n")
    with pytest.raises(TableError, match="not a readable CSV file"):
        read_table(huge, COLUMNS)


def test_non_finite_in_binary_formats_names_the_row(tmp_path):
    data = recording()
    data["valve_right_v"][7] = np.nan
    with pytest.raises(TableError, match=r"row 8: valve_right_v = nan is not finite"):
        read_table(write(tmp_path / "nan.parquet", data), COLUMNS)


def test_run_writes_the_series_as_parquet_too(tmp_path, capsys):
    from pam_axis.scenarios.outputs.results import read_timeseries_csv

    out = tmp_path / "run"
    assert main(["run", "nominal", "--duration-s", "0.2", "--out", str(out)]) == 0, capsys.readouterr().err
    csv_series = read_timeseries_csv(out / "timeseries.csv")
    parquet = read_table(out / "timeseries.parquet", list(csv_series), min_rows=1)
    for name, values in csv_series.items():
        np.testing.assert_array_equal(parquet.columns[name], values)
