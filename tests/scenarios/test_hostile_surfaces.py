"""Hostile input on parameter files, tables, recordings, identify and the output paths.

Every refusal is one line, exit 2, before any simulation (the twin's step fails the test if it is called), and
nothing the command did not write is deleted.
"""

from __future__ import annotations

import contextlib
import io
import os
import signal
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from hostile_helpers import everything_under, refuse

from pam_axis.atomic import OutputError, reserve, write_file
from pam_axis.limits import MAX_SIM_TIME_S
from pam_axis.scenarios.cli.main import main
from pam_axis.tables import TableError, read_table

REPO = Path(__file__).resolve().parents[2]
BENCH = REPO / "examples" / "bench"
REC = REPO / "examples" / "rig" / "rec.csv"
HELD_OUT = REPO / "examples" / "rig" / "held_out.csv"


@contextlib.contextmanager
def deadline(seconds: int = 20) -> Iterator[None]:
    """Fail (instead of hanging the suite) if the block takes longer than ``seconds``."""

    def expired(signum, frame):
        raise AssertionError(f"still running after {seconds} s: the input was not refused")

    previous = signal.signal(signal.SIGALRM, expired)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


# ------------------------------------------------------------------------------------------- ownership


@pytest.mark.parametrize("name", ["figure.png", "metrics.json"])
def test_overwrite_never_deletes_a_folder_named_like_a_result_file(name, workdir, capsys):
    out = workdir / "D"
    (out / name).mkdir(parents=True)
    (out / name / "thesis.tex").write_text("years of work", encoding="utf-8")
    (out / "timeseries.csv").write_text("t_s\n0\n", encoding="utf-8")
    refuse(["run", "nominal", "--out", str(out), "--overwrite"], f"does not write ({name})", capsys, workdir)
    assert (out / name / "thesis.tex").read_text(encoding="utf-8") == "years of work"


def test_overwrite_never_follows_a_symlink_named_like_a_result_file(workdir, capsys):
    out = workdir / "D"
    out.mkdir()
    (workdir / "mine.png").write_bytes(b"png")
    (out / "figure.png").symlink_to(workdir / "mine.png")
    refuse(
        ["run", "nominal", "--out", str(out), "--overwrite"], "does not write (figure.png)", capsys, workdir
    )
    assert (workdir / "mine.png").read_bytes() == b"png"


def test_recording_inside_out_is_refused(workdir, capsys):
    out = workdir / "D"
    for rec in (out / "timeseries.csv", out / "sub" / "rec.csv", out / "rec.csv"):
        refuse(
            ["run", "nominal", "--out", str(out), "--recording", str(rec)], "is inside --out", capsys, workdir
        )


def test_a_recording_another_process_writes_is_refused_at_once(workdir, capsys):
    rec = workdir / "rec.csv"
    with reserve(rec, flag="--recording", kind="file"):
        err = refuse(["run", "nominal", "--recording", str(rec)], "another pam-axis process", capsys, workdir,
                     keep=(".rec.csv.lock",))  # fmt: skip
    assert "--recording" in err


def test_a_recording_written_meanwhile_is_not_replaced_without_overwrite(tmp_path):
    target = tmp_path / "rec.csv"
    write_file(target, "first\n", replace=False)
    with pytest.raises(OutputError, match="another process wrote it meanwhile"):
        write_file(target, "second\n", replace=False)
    assert target.read_text(encoding="utf-8") == "first\n"
    assert os.listdir(tmp_path) == ["rec.csv"]  # no temporary file left
    write_file(target, "second\n")  # --overwrite
    assert target.read_text(encoding="utf-8") == "second\n"


@pytest.mark.parametrize(
    "where, message",
    [
        ("missing/rec.csv", "no such directory"),
        ("/proc/rec.csv", "cannot write in /proc"),
        ("/proc/self/rec.csv", "cannot write in /proc/self"),
    ],
)
def test_recording_into_a_missing_folder_or_proc_is_refused_before_the_run(where, message, workdir, capsys):
    refuse(["run", "nominal", "--recording", where], message, capsys, workdir.parent)


def test_params_out_is_checked_like_every_output(workdir, capsys):
    refuse(["params", "--toml", "--out", "/proc/p.toml"], "cannot write in /proc", capsys, workdir.parent)
    refuse(["params", "--toml", "--out", "no/p.toml"], "no such directory", capsys, workdir.parent)
    (workdir / "link.toml").symlink_to(workdir / "gone.toml")
    refuse(["params", "--toml", "--out", "link.toml"], "which does not exist", capsys, workdir.parent)
    assert (workdir / "link.toml").is_symlink() and not (workdir / "gone.toml").exists()
    (workdir / "p.toml").write_text("mine\n", encoding="utf-8")
    err = refuse(
        ["params", "--toml", "--out", "p.toml"], "exists (choose another name)", capsys, workdir.parent
    )
    assert "--overwrite" not in err
    assert (workdir / "p.toml").read_text(encoding="utf-8") == "mine\n"


# ------------------------------------------------------------------------------------- parameter files


def test_parameter_file_not_utf8_names_the_parameter_file(workdir, capsys):
    (workdir / "p.toml").write_bytes(b"[muscle]\nlength = 0.8 # \xff\xfe\n")
    refuse(["params", "--plant", "p.toml"], "p.toml: not UTF-8 text", capsys, workdir.parent)
    (workdir / "sc.toml").write_text(
        'name = "x"\n[trajectory]\nstart_m = 0.0\nwaypoints_m = [0.1]\n[plant]\nparameters = "p.toml"\n',
        encoding="utf-8",
    )
    refuse(["run", "sc.toml"], "p.toml: not UTF-8 text", capsys, workdir.parent)


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        # the parser alone takes minutes: refused before it, for what it is
        ("a" + ".a" * 50_000 + " = 1\n", "more than 64 dot-separated parts in a row"),
        ("x = " + "[" * 5000 + "]" * 5000 + "\n", "nested too deeply"),
        ("[muscle]\nx = " + "{a = " * 2000 + "1" + "}" * 2000 + "\n", "nested too deeply"),
    ],
)
def test_deeply_nested_parameter_file_is_refused(text, reason, workdir, capsys):
    (workdir / "deep.toml").write_text(text, encoding="utf-8")
    with deadline():
        refuse(["params", "--plant", "deep.toml"], reason, capsys, workdir.parent)
        refuse(["run", "nominal", "--controller-model", "deep.toml"], reason, capsys, workdir.parent)


def test_parameter_file_size_is_bounded(workdir, capsys):
    big = workdir / "big.toml"
    with open(big, "wb") as fh:
        fh.truncate(3 << 30)  # 3 GB, sparse: refused by its size, never read
    with deadline():
        for argv in (["params", "--plant", "big.toml"], ["run", "nominal", "--plant", "big.toml"]):
            refuse(argv, "at most 1048576", capsys, workdir.parent)


@pytest.mark.parametrize(
    "argv",
    [
        ["params", "--plant", "fifo.toml"],
        ["run", "nominal", "--plant", "fifo.toml"],
        ["replay", "in.csv", "--out", "o", "--plant", "fifo.toml"],
        ["identify", "dynamics", str(REC), "--out", "o", "--plant", "fifo.toml"],
        ["identify", "force", "fifo.csv", "--out", "o"],
        ["replay", "fifo.csv", "--out", "o"],
    ],
)
def test_a_fifo_is_refused_not_read(argv, workdir, capsys):
    os.mkfifo(workdir / "fifo.toml")
    os.mkfifo(workdir / "fifo.csv")
    (workdir / "in.csv").write_text("t_s,valve_left_v,valve_right_v\n0,5,5\n0.1,5,5\n", encoding="utf-8")
    with deadline():
        refuse(argv, "is a FIFO, not a regular file", capsys, workdir.parent)


@pytest.mark.parametrize(
    "body, message",
    [
        ("[muscle]\nforce_alpha = [0.0, 0.0, 0.0, 0.0]\n", "muscle.force_alpha gives Fbar = 0"),
        ("[muscle]\nforce_alpha = [-200.0, 0.0, 0.0, 0.0]\n", "must pull harder"),
        ("[muscle]\nvolume_a = [0.0, 0.0, 0.0, 0.0]\n", "muscle.volume_a gives a volume of 0"),
        ("[muscle]\nvolume_a = [-1e-4, 0.0, 0.0, 0.0]\n", "volume must be positive"),
    ],
)
def test_physically_meaningless_model_files_are_refused(body, message, workdir, capsys):
    (workdir / "m.toml").write_text(body, encoding="utf-8")
    for argv in (
        ["params", "--plant", "m.toml"],
        ["run", "nominal", "--plant", "m.toml"],
        ["run", "nominal", "--controller-model", "m.toml"],
        ["replay", "in.csv", "--out", "o", "--plant", "m.toml"],
    ):
        (workdir / "in.csv").write_text("t_s,valve_left_v,valve_right_v\n0,5,5\n0.1,5,5\n", encoding="utf-8")
        refuse(argv, message, capsys, workdir.parent)
        (workdir / "in.csv").unlink()
    assert not (workdir / "MUJOCO_LOG.TXT").exists()


def test_user_text_in_messages_is_escaped_and_shortened(workdir, capsys):
    (workdir / "k.toml").write_text('[mechanics]\n"bad\\nkey\\nhere" = 1.0\n', encoding="utf-8")
    err = refuse(
        ["params", "--plant", "k.toml"], "unknown key mechanics.bad\\nkey\\nhere", capsys, workdir.parent
    )
    (workdir / "v.toml").write_text(f'[mechanics]\nlever_length = "{"x" * 200_000}"\n', encoding="utf-8")
    err = refuse(["params", "--plant", "v.toml"], "mechanics.lever_length", capsys, workdir.parent)
    assert len(err) < 700
    (workdir / "h.csv").write_text('"t\ns",valve_left_v\n0,1\n', encoding="utf-8")
    err = refuse(["replay", "h.csv", "--out", "o"], "missing column", capsys, workdir.parent)
    assert "'t\\ns'" in err


def test_mujoco_warnings_stay_out_of_stderr_and_the_working_directory(tmp_path, monkeypatch, capfd):
    import mujoco

    from pam_axis.twin import plant

    monkeypatch.chdir(tmp_path)
    model = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><body><joint type="slide"/><geom size=".1"/></body></worldbody></mujoco>'
    )
    data = mujoco.MjData(model)
    data.qpos[:] = np.nan
    mujoco.mj_step(model, data)
    assert data.warning[mujoco.mjtWarning.mjWARN_BADQPOS].number == 1  # still counted for the plant
    assert "QPOS" in plant.MUJOCO_WARNINGS[-1]
    assert os.listdir(tmp_path) == []
    assert "WARNING" not in capfd.readouterr().err


# ----------------------------------------------------------------------------------------------- tables


def _mat(tmp_path: Path, **columns) -> Path:
    import scipy.io

    path = tmp_path / "t.mat"
    scipy.io.savemat(path, columns)
    return path


def test_mat_files_that_are_empty_truncated_or_zero_are_one_line(tmp_path):
    good = _mat(tmp_path, a=np.arange(10.0), b=np.arange(10.0))
    data = good.read_bytes()
    for name, content in (("empty", b""), ("zero", b"\0" * 4096), ("truncated", data[: len(data) // 3])):
        path = tmp_path / f"{name}.mat"
        path.write_bytes(content)
        with pytest.raises(TableError) as info:
            read_table(path, ("a", "b"))
        assert f"{name}.mat" in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize(
    "value, kind",
    [(np.arange(10.0) + 1j, "complex"), (np.arange(10) % 2 == 0, "logical")],
)
def test_mat_complex_and_logical_columns_are_refused(value, kind, tmp_path):
    path = _mat(tmp_path, a=value, b=np.arange(10.0))
    with pytest.raises(TableError, match=f"variable a is {kind}"):
        read_table(path, ("a", "b"))
    path = _mat(tmp_path, s={"a": value, "b": np.arange(10.0)})  # the same as fields of one struct
    with pytest.raises(TableError, match=f"variable a is {kind}"):
        read_table(path, ("a", "b"))
    path = _mat(tmp_path, a=np.arange(10, dtype=np.uint8), b=np.arange(10.0))  # uint8 is a number
    assert read_table(path, ("a", "b")).columns["a"].tolist() == list(range(10))


def test_parquet_bool_is_refused_like_mat_logical(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = tmp_path / "t.parquet"
    pq.write_table(pa.table({"a": [True, False] * 5, "b": np.arange(10.0)}), path)
    with pytest.raises(TableError, match="column a has type bool"):
        read_table(path, ("a", "b"))


def test_table_size_and_rows_are_bounded(tmp_path, monkeypatch):
    import pam_axis.tables as tables

    big = tmp_path / "big.csv"
    with open(big, "wb") as fh:
        fh.truncate(2 << 30)  # 2 GB, sparse: refused by its size, never read
    with deadline(), pytest.raises(TableError, match="at most 268435456"):
        read_table(big, ("a",))
    monkeypatch.setattr(tables, "MAX_TABLE_ROWS", 100)
    rows = tmp_path / "rows.csv"
    rows.write_text("a\n" + "1\n" * 101, encoding="utf-8")
    with pytest.raises(TableError, match="more than 100 rows"):
        read_table(rows, ("a",))
    rows.write_text("a\n" + "1\n" * 100, encoding="utf-8")
    assert len(read_table(rows, ("a",))) == 100


# ----------------------------------------------------------------------------------------- identify


def _recording(path: Path, seconds: float, scale: float = 1.0) -> Path:
    n = 200
    t = np.linspace(0.0, seconds, n)
    u = 5.0 + np.sin(np.linspace(0, 20, n))
    p = scale * (3e5 + 1e4 * np.sin(np.linspace(0, 13, n)))
    buf = io.StringIO()
    buf.write("t_s,valve_left_v,valve_right_v,z_m,p_left_pa,p_right_pa\n")
    for row in zip(t, u, 10 - u, np.zeros(n), p, p, strict=True):
        buf.write(",".join(repr(float(x)) for x in row) + "\n")
    path.write_text(buf.getvalue(), encoding="utf-8")
    return path


def test_identify_dynamics_recordings_are_bounded_and_in_pa(workdir, capsys):
    long = _recording(workdir / "long.csv", 20_000.0)
    refuse(
        ["identify", "dynamics", str(long), "--out", "o"],
        f"at most {MAX_SIM_TIME_S:g} s",
        capsys,
        workdir.parent,
    )
    bar = _recording(workdir / "bar.csv", 0.398, scale=1e-5)
    refuse(["identify", "dynamics", str(bar), "--out", "o"], "that looks like bar", capsys, workdir.parent)


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--fit", ""], "--fit '': name at least one parameter"),
        (["--fit", " , "], "name at least one parameter"),
        (["--fit", "simulation.timestep"], "the simulation settings are not fitted"),
        (["--fix", " , "], "--fix ' , ': name at least one parameter"),
        (["--fix", "mechanics.nope"], "--fix 'mechanics.nope': not a numeric key"),
        (["--fix", "mechanics.carriage_mass,mechanics.carriage_mass"], "named twice"),
        (["--fit", "mechanics.carriage_mass", "--fix", "mechanics.carriage_mass"], "also named in --fit"),
        (["--fit", "valve.leakage", "--fix", "valve.leakage,valve.overlap"], "also named in --fit"),
        (["--fit", "sensors.encoder_resolution"], "the sensors settings are not fitted"),
        (["--fit", "mechanics.rocker_mass"], "an end of its range"),
        (["--validate", str(REC)], "is also a recording of the fit"),
        (["--workers", "100000"], "is more than the"),
        (["--workers", "100000", "--engine", "dask"], "a local Dask cluster"),
    ],
)
def test_identify_dynamics_options_are_checked_before_the_fit(extra, message, workdir, capsys):
    refuse(["identify", "dynamics", str(REC), "--out", "o", *extra], message, capsys, workdir.parent)


def test_identify_dynamics_same_recording_twice_is_refused(workdir, capsys):
    (workdir / "copy.csv").symlink_to(REC)
    refuse(
        ["identify", "dynamics", str(REC), "copy.csv", "--out", "o"], "given twice", capsys, workdir.parent
    )
    refuse(["identify", "dynamics", str(REC), "--validate", "copy.csv", "--out", "o"], "also a recording",
           capsys, workdir.parent)  # fmt: skip


def _negated(name: str, column: str, workdir: Path) -> Path:
    lines = (BENCH / name).read_text(encoding="utf-8").splitlines()
    header = lines[0].split(",")
    i = header.index(column)
    out = [lines[0]]
    for line in lines[1:]:
        cells = line.split(",")
        cells[i] = repr(-float(cells[i]))
        out.append(",".join(cells))
    path = workdir / name
    path.write_text("\n".join(out) + "\n", encoding="utf-8")
    return path


@pytest.mark.parametrize(
    "what, name, column, message",
    [
        ("force", "force.csv", "force_n", "a muscle pulls"),
        ("valve", "valve_flow.csv", "mass_flow_kg_s", "mass_flow_kg_s has the wrong sign"),
    ],
)
def test_negated_bench_data_are_refused(what, name, column, message, workdir, capsys):
    bench = _negated(name, column, workdir)
    refuse(["identify", what, str(bench), "--out", "o"], message, capsys, workdir.parent)


def test_identify_overwrite_replaces_only_its_own_result(workdir, capsys):
    out = workdir / "o"
    assert main(["identify", "volume", str(BENCH / "volume.csv"), "--out", str(out)]) == 0
    first = (out / "identified.toml").read_text(encoding="utf-8")
    capsys.readouterr()
    err = refuse(["identify", "volume", str(BENCH / "volume.csv"), "--out", str(out)], "give --overwrite",
                 capsys, workdir.parent)  # fmt: skip
    assert main(["identify", "volume", str(BENCH / "volume.csv"), "--out", str(out), "--overwrite"]) == 0
    assert (out / "identified.toml").read_text(encoding="utf-8").splitlines()[1:] == first.splitlines()[1:]
    (out / "notes.md").write_text("mine", encoding="utf-8")
    before = everything_under(out)
    err = refuse(["identify", "volume", str(BENCH / "volume.csv"), "--out", str(out), "--overwrite"],
                 "does not write (notes.md)", capsys, workdir.parent)  # fmt: skip
    assert "Traceback" not in err and everything_under(out) == before
