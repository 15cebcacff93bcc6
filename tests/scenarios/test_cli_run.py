"""``pam-axis run`` and ``pam-axis list``: result files, metrics, reproducibility, bad input, interruption."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pam_axis.scenarios.cli import main as cli
from pam_axis.scenarios.cli import progress
from pam_axis.scenarios.cli import run as cmd_run
from pam_axis.scenarios.closed_loop.loop import COLUMNS
from pam_axis.scenarios.outputs.metrics import compute_metrics
from pam_axis.scenarios.outputs.results import RUN_FILES, read_timeseries_csv
from pam_axis.scenarios.schema.scenario import builtin_names, load_scenario_file

SHORT = ["--duration-s", "0.6"]


def files_under(root: Path) -> list[str]:
    """Every file and directory below root (hidden ones too), relative."""
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


def run_cli(args: list[str]) -> int:
    return cli.main(["run", *args])


def test_run_writes_the_four_files_and_metrics_agree_with_the_csv(workdir, capsys):
    assert run_cli(["nominal", "--duration-s", "1.8", "--out", "out"]) == 0  # 1.8 s: steady samples too
    out = workdir / "out"
    assert sorted(os.listdir(out)) == sorted(RUN_FILES)
    assert files_under(workdir) == ["out", *[f"out/{f}" for f in sorted(RUN_FILES)]]  # no temp left over
    series = read_timeseries_csv(out / "timeseries.csv")
    assert tuple(series) == COLUMNS
    assert len(series["t_s"]) == 900 and series["t_s"][-1] == pytest.approx(1.798)
    metrics = json.loads((out / "metrics.json").read_text())
    recomputed = compute_metrics(series)
    assert recomputed["samples_steady"] > 0 and recomputed["samples_moving"] > 0
    for key, value in recomputed.items():
        assert metrics[key] == value, key  # full-precision CSV: recomputed exactly
    for key in ("scenario", "wall_time_s", "real_time_factor", "diverged"):
        assert key in metrics
    assert metrics["scenario"] == "nominal" and metrics["diverged"] is False
    assert metrics["real_time_factor"] == pytest.approx(metrics["sim_time_s"] / metrics["wall_time_s"])
    resolved = load_scenario_file(out / "scenario.toml")
    assert resolved.duration_s == 1.8 and resolved.name == "nominal"
    assert (out / "figure.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = capsys.readouterr().out
    assert "max position error" in text and "steady" in text and "figure: out/figure.png" in text


def test_default_out_dir_and_no_recording_when_headless(workdir):
    assert run_cli(["nominal", *SHORT]) == 0
    (run_dir,) = (workdir / "runs").iterdir()
    assert run_dir.name.startswith("nominal-")
    assert sorted(os.listdir(run_dir)) == sorted(RUN_FILES)
    assert not list(workdir.rglob("*.rrd"))


def test_overrides_reach_the_run(workdir):
    assert run_cli(["nominal", *SHORT, "--out", "o", "--mass-kg", "43", "--seed", "5", "--no-observer"]) == 0
    sc = load_scenario_file(workdir / "o" / "scenario.toml")
    assert (sc.plant.carriage_mass_kg, sc.plant.seed, sc.controller.observer) == (43.0, 5, False)
    series = read_timeseries_csv(workdir / "o" / "timeseries.csv")
    assert np.all(series["tau_u_hat_nm"] == 0.0)  # exact: the observer is off and reports 0.0


def test_resolved_scenario_repeats_the_run(workdir):
    assert run_cli(["sine", *SHORT, "--out", "a"]) == 0
    assert run_cli([str(workdir / "a" / "scenario.toml"), "--out", "b"]) == 0
    a, b = (read_timeseries_csv(workdir / d / "timeseries.csv") for d in ("a", "b"))
    for col in COLUMNS:
        if col != "nmpc_time_s":
            np.testing.assert_array_equal(a[col], b[col], err_msg=col)


def test_same_seed_gives_identical_timeseries(workdir):
    """Identical except ``nmpc_time_s``, the controller's measured wall-clock compute time."""
    for d, seed in (("s1", "3"), ("s2", "3"), ("s3", "4")):
        assert run_cli(["nominal", *SHORT, "--out", d, "--seed", seed]) == 0

    def lines_without_compute_time(d: str) -> list[str]:
        rows = (workdir / d / "timeseries.csv").read_text().splitlines()
        return [row.rsplit(",", 1)[0] for row in rows]

    assert (workdir / "s1" / "timeseries.csv").read_text().splitlines()[0].endswith(",nmpc_time_s")
    assert lines_without_compute_time("s1") == lines_without_compute_time("s2")
    assert lines_without_compute_time("s1") != lines_without_compute_time("s3")  # the seed matters


BAD_FILE = 'name = "bad"\n[plant]\ncarriage_mass_kg = -2.0\n'
BAD_CASES = {
    "unknown scenario": (["nope"], ["unknown scenario 'nope'", "nominal"]),
    "missing file": (["absent.toml"], ["absent.toml: no such scenario file"]),
    "out of range in file": (["FILE"], ["plant.carriage_mass_kg = -2.0", "(0, 500] kg"]),
    "bad mass option": (
        ["nominal", "--mass-kg", "-1"],
        ["--mass-kg", "plant.carriage_mass_kg", "(0, 500] kg"],
    ),
    "bad duration option": (
        ["nominal", "--duration-s", "0"],
        ["--duration-s", "duration_s", "[0.004, 3600] s"],
    ),
    "bad seed option": (["nominal", "--seed", "-4"], ["--seed", "plant.seed", "[0, 4294967295]"]),
    "out not empty": (["nominal", "--out", "full"], ["--out full", "not empty"]),
    "out is a file": (["nominal", "--out", "afile"], ["--out afile", "not a directory"]),
    "save suffix": (["nominal", "--save", "run.txt"], ["--save run.txt", ".rrd"]),
    "save inside out": (
        ["nominal", "--out", "o", "--save", "o/run.rrd"],
        ["--save o/run.rrd", "outside --out"],
    ),
    "two rerun sinks": (["nominal", "--save", "r.rrd", "--spawn"], ["--save and --spawn", "choose one"]),
    "planner rejects": (["SINE"], ["trajectory", "max_velocity", "exceeds"]),
    "event after derived end": (["LATE"], ["events[0].time_s = 99.0", "out of range"]),
    "start the plant cannot hold": (["HIGH", "--save", "r.rrd"], ["cannot rest at the start", "p_left"]),
}
SINE_TOO_FAST = 'name = "fast"\n[trajectory]\nkind = "sine"\namplitude_m = 0.3\nperiod_s = 1.0\n'
LATE_EVENT = 'name = "late"\n[[events]]\ntime_s = 99.0\ncarriage_mass_kg = 30.0\n'
HIGH_START = 'name = "high"\n[trajectory]\nmean_pressure_bar = 6.5\nstart_m = 0.33\nwaypoints_m = [0.0]\n'
FILES = {"FILE": BAD_FILE, "SINE": SINE_TOO_FAST, "LATE": LATE_EVENT, "HIGH": HIGH_START}


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_bad_input_exit_2_one_line_nothing_written(case, workdir, capsys):
    args, parts = BAD_CASES[case]
    (workdir / "full").mkdir()
    (workdir / "full" / "keep.txt").write_text("x")
    (workdir / "afile").write_text("x")
    for name, text in FILES.items():
        (workdir / f"{name.lower()}.toml").write_text(text)
    args = [str(workdir / f"{a.lower()}.toml") if a in FILES else a for a in args]
    before = files_under(workdir)
    assert run_cli(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("pam-axis: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    for part in parts:
        assert part in err, err
    assert files_under(workdir) == before


def test_argparse_type_errors_exit_2(workdir, capsys):
    with pytest.raises(SystemExit) as info:
        run_cli(["nominal", "--mass-kg", "heavy"])
    assert info.value.code == 2 and files_under(workdir.parent) == ["work"]


class Interrupt(KeyboardInterrupt):
    pass


def test_ctrl_c_during_the_run_leaves_nothing(workdir, monkeypatch, capsys):
    calls = {"n": 0}
    original = progress.ProgressBar.update

    def interrupting(self, done, total=None):
        calls["n"] += 1
        if calls["n"] == 20:
            raise Interrupt
        original(self, done, total)

    monkeypatch.setattr(progress.ProgressBar, "update", interrupting)
    assert run_cli(["nominal", *SHORT, "--save", "run.rrd"]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert files_under(workdir.parent) == ["work"]


@pytest.mark.parametrize("with_rrd", [False, True])
def test_ctrl_c_while_writing_leaves_nothing(with_rrd, workdir, monkeypatch):
    """Interrupted after the CSV and the scenario are written, while the figure is drawn."""
    seen = {}

    def interrupted_figure(self, series, path, title=None, events=()):
        seen["partial"] = sorted(os.listdir(Path(path).parent))
        seen["figure process"] = self._proc
        raise Interrupt

    monkeypatch.setattr(cmd_run.FigureProcess, "draw", interrupted_figure)
    extra = ["--save", "run.rrd"] if with_rrd else []
    assert run_cli(["nominal", *SHORT, "--out", "runs/deep/out", *extra]) == 130
    assert seen["partial"] == ["scenario.toml", "timeseries.csv", "timeseries.parquet"]
    assert files_under(workdir.parent) == ["work"]  # not even the parents that were made for it
    assert seen["figure process"] is not None and seen["figure process"].returncode is not None  # stopped


def test_failed_run_exit_1_names_sim_time_and_keeps_its_files(workdir, capsys):
    (workdir / "push.toml").write_text(
        'name = "push"\n[trajectory]\nstart_m = -0.33\nwaypoints_m = [-0.33]\nlead_in_s = 1.0\n'
        '[[events]]\ntime_s = 0.1\nvalve_stuck_v = 10.0\nvalve = "left"\nduration_s = 2.0\n'
        '[[events]]\ntime_s = 0.1\nvalve_stuck_v = 0.0\nvalve = "right"\nduration_s = 2.0\n'
    )
    assert run_cli(["push.toml", "--out", "o"]) == 1
    err = capsys.readouterr().err
    assert "run failed: t = " in err and "end stop" in err
    metrics = json.loads((workdir / "o" / "metrics.json").read_text())
    assert metrics["diverged"] is True and "end stop" in metrics["error"]
    series = read_timeseries_csv(workdir / "o" / "timeseries.csv")
    assert np.all(np.isfinite(series["z_m"])) and series["t_s"][-1] < 1.0


def test_save_writes_a_readable_recording(workdir, capsys):
    from rerun.chunk import RrdReader

    assert run_cli(["nominal", *SHORT, "--out", "o", "--save", "run.rrd"]) == 0
    assert "recording: run.rrd" in capsys.readouterr().out
    timelines = set()
    for chunk in RrdReader(str(workdir / "run.rrd")).stream():
        timelines.update(chunk.timeline_names)
    assert "sim_time" in timelines
    assert sorted(p.name for p in workdir.iterdir()) == ["o", "run.rrd"]


def test_list_names_every_builtin(capsys):
    assert cli.main(["list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == builtin_names()
    assert all(len(line.split(maxsplit=1)) == 2 for line in lines)


def test_console_script_smoke(tmp_path):
    exe = Path(sys.executable).with_name("pam-axis")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "pam_axis.scenarios.cli.main"]
    proc = subprocess.run([*cmd, "run", "nominal", "--duration-s", "0.5", "--out", str(tmp_path / "o")],
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "max position error" in proc.stdout
    assert proc.stderr == ""  # not a terminal: no progress bar
    assert sorted(os.listdir(tmp_path / "o")) == sorted(RUN_FILES)


def test_write_run_is_all_or_nothing(tmp_path):
    from pam_axis.scenarios.outputs.results import OutputError, reserve_out_dir, write_run

    series = {"t_s": np.array([0.0, 0.002]), "z_m": np.array([0.1, 0.2])}

    def broken_figure(series, path):
        raise RuntimeError("figure failed")

    with pytest.raises(RuntimeError, match="figure failed"):
        write_run(
            tmp_path / "a" / "b", series=series, metrics={"x": 1.0}, scenario_toml="", figure=broken_figure
        )
    assert files_under(tmp_path) == []
    (tmp_path / "empty").mkdir()
    out = write_run(
        tmp_path / "empty", series=series, metrics={"x": float("nan")}, scenario_toml="", figure=None
    )
    assert sorted(os.listdir(out)) == [
        "metrics.json",
        "scenario.toml",
        "timeseries.csv",
        "timeseries.parquet",
    ]
    assert json.loads((out / "metrics.json").read_text()) == {"x": None}
    back = read_timeseries_csv(out / "timeseries.csv")
    np.testing.assert_array_equal(back["z_m"], series["z_m"])
    with pytest.raises(OutputError, match="not empty"):
        reserve_out_dir(out)


def test_default_out_dir_never_reuses_a_directory(tmp_path):
    import datetime as dt

    from pam_axis.scenarios.outputs.results import default_out_dir

    now = dt.datetime(2026, 1, 2, 3, 4, 5, tzinfo=dt.UTC)
    first = default_out_dir("nominal", root=tmp_path, now=now)
    assert first == tmp_path / "nominal-20260102-030405"
    first.mkdir()
    assert default_out_dir("nominal", root=tmp_path, now=now) == tmp_path / "nominal-20260102-030405-2"


class FakeTerminal:
    def __init__(self, tty: bool) -> None:
        self.tty, self.text = tty, ""

    def isatty(self) -> bool:
        return self.tty

    def write(self, s: str) -> None:
        self.text += s

    def flush(self) -> None:
        pass


def test_progress_bar_draws_on_a_terminal_only():
    term = FakeTerminal(True)
    with progress.ProgressBar(2.0, label="run", stream=term, min_interval_s=0.0) as bar:
        bar(1.0)
        bar(2.0)
    assert "run [" in term.text and " 50.0 %" in term.text and "100.0 %" in term.text
    assert term.text.endswith("\n")
    pipe = FakeTerminal(False)
    with progress.ProgressBar(2.0, stream=pipe) as bar:
        bar(1.0)
    assert pipe.text == ""


def test_rerun_flags_parse_as_documented():
    parser = cli.build_parser()
    args = parser.parse_args(["run", "nominal", "--connect", "rerun+http://127.0.0.1:9876/proxy"])
    assert args.connect == "rerun+http://127.0.0.1:9876/proxy" and args.scenario == "nominal"
    args = parser.parse_args(["run", "nominal", "--connect"])
    assert args.connect is True
    args = parser.parse_args(["run", "nominal", "--save", "x.rrd"])
    assert (args.save, args.spawn, args.serve, args.connect, args.stdout) == (
        "x.rrd",
        False,
        False,
        False,
        False,
    )
