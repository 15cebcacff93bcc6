"""``pam-axis replay``: open-loop replay of recorded valve voltages; bad files fail cleanly."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pam_axis.scenarios.cli.main import main
from pam_axis.scenarios.outputs.results import read_timeseries_csv
from pam_axis.scenarios.replay import OUTPUT_COLUMNS, read_input
from pam_axis.twin.plant import Twin

REQUIRED_OUT = (
    "t_s,z_m,phi_rad,phi_dot_rad_s,p_left_pa,p_right_pa,force_left_n,force_right_n,valve_left_v,valve_right_v"
).split(",")


def write_csv(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def good_input(path: Path, duration: float = 0.3) -> Path:
    t = np.arange(0.0, duration + 1e-9, 0.001)
    u_l = 5.0 + 1.5 * np.sin(2 * np.pi * 3 * t)
    lines = ["t_s,valve_left_v,valve_right_v,comment_ignored"]
    lines += [f"{a!r},{b!r},{10.0 - b!r},x" for a, b in zip(t.tolist(), u_l.tolist(), strict=True)]
    return write_csv(path, "\n".join(lines) + "\n")


def test_good_replay_writes_timeseries(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = good_input(tmp_path / "in.csv")
    out = tmp_path / "out"
    assert main(["replay", str(src), "--out", str(out), "--z0-m", "-0.05", "--p-mean0-bar", "4"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["timeseries.csv", "timeseries.parquet"]
    series = read_timeseries_csv(out / "timeseries.csv")
    assert list(series) == list(OUTPUT_COLUMNS)
    assert set(REQUIRED_OUT) <= set(series)
    assert len(series["t_s"]) == 151  # initial row + 150 periods of 2 ms
    np.testing.assert_allclose(np.diff(series["t_s"]), 2e-3, atol=1e-12)
    assert series["z_m"][0] == pytest.approx(-0.05)
    assert series["z_m"].max() > -0.04  # the left valve opens first: the carriage moves to +x
    # the valve columns are the input sampled and held at each row's time
    inputs = read_input(src)
    for t, u_l, u_r in zip(series["t_s"], series["valve_left_v"], series["valve_right_v"], strict=True):
        assert (u_l, u_r) == inputs.voltages_at(t)
    assert "wrote" in capsys.readouterr().out


def test_replay_equals_stepping_the_twin(tmp_path: Path) -> None:
    """The replay is the twin stepped with the held voltages, nothing else."""
    src = good_input(tmp_path / "in.csv", duration=0.1)
    out = tmp_path / "out"
    assert main(["replay", str(src), "--out", str(out), "--seed", "5"]) == 0
    series = read_timeseries_csv(out / "timeseries.csv")
    inputs = read_input(src)
    twin = Twin(seed=5)
    with twin:
        twin.reset(0.0, *twin.equilibrium_pressures(0.0, 4e5))
        z = [twin.state().z]
        for k in range(50):
            twin.step(inputs.voltages_at(k * 2e-3))
            z.append(twin.state().z)
    np.testing.assert_array_equal(series["z_m"], np.array(z))


BAD_FILES = {
    "missing_column": ("t_s,valve_left_v\n0,5\n0.1,5\n", "missing column(s) valve_right_v"),
    "non_monotonic": (
        "t_s,valve_left_v,valve_right_v\n0,5,5\n0.2,5,5\n0.1,5,5\n",
        "line 4: t_s = 0.1 does not",
    ),
    "repeated_time": (
        "t_s,valve_left_v,valve_right_v\n0,5,5\n0,5,5\n",
        "line 3: t_s = 0.0 does not increase",
    ),
    "nan": ("t_s,valve_left_v,valve_right_v\n0,5,5\n0.1,nan,5\n", "line 3: valve_left_v = nan is not finite"),
    "inf": (
        "t_s,valve_left_v,valve_right_v\n0,5,5\n0.1,5,inf\n",
        "line 3: valve_right_v = inf is not finite",
    ),
    "above_10V": (
        "t_s,valve_left_v,valve_right_v\n0,5,5\n0.1,10.5,5\n",
        "valve_left_v = 10.5 V is outside 0..10",
    ),
    "below_0V": (
        "t_s,valve_left_v,valve_right_v\n0,-0.1,5\n0.1,5,5\n",
        "line 2: valve_left_v = -0.1 V is outside",
    ),
    "not_a_number": (
        "t_s,valve_left_v,valve_right_v\n0,5,5\n0.1,five,5\n",
        "valve_left_v = 'five' is not a number",
    ),
    "short_row": (
        "t_s,valve_left_v,valve_right_v\n0,5,5\n0.1,5\n",
        "line 3: valve_right_v = '' is not a number",
    ),
    "empty": ("", "empty file"),
    "one_row": ("t_s,valve_left_v,valve_right_v\n0,5,5\n", "needs at least two rows"),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_file_one_line_error_exit_2_nothing_written(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text, message = BAD_FILES[case]
    src = write_csv(tmp_path / "in.csv", text)
    out = tmp_path / "out"
    assert main(["replay", str(src), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("pam-axis: error: ")
    assert message in err
    assert "Traceback" not in err
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.csv"]  # no temporary left behind


def test_missing_file_and_bad_options(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    assert main(["replay", str(tmp_path / "nope.csv"), "--out", str(out)]) == 2
    assert "cannot read" in capsys.readouterr().err
    src = good_input(tmp_path / "in.csv", duration=0.01)
    assert main(["replay", str(src), "--out", str(out), "--z0-m", "0.5"]) == 2
    assert "end stops" in capsys.readouterr().err
    assert main(["replay", str(src), "--out", str(out), "--p-left0-bar", "4"]) == 2
    assert "give both" in capsys.readouterr().err
    assert main(["replay", str(src), "--out", str(out), "--mass-kg", "-3"]) == 2
    assert "carriage_mass" in capsys.readouterr().err
    assert not out.exists()
    out.mkdir()
    (out / "old.csv").write_text("x")
    assert main(["replay", str(src), "--out", str(out)]) == 2
    assert "not empty" in capsys.readouterr().err


def test_twin_failure_exit_1_with_rows_up_to_it(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Full valves one way for 3 s: the carriage hits the end stop; the rows up to then are written."""
    src = write_csv(tmp_path / "in.csv", "t_s,valve_left_v,valve_right_v\n0,10,0\n3,10,0\n")
    out = tmp_path / "out"
    assert main(["replay", str(src), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "end stop" in err and "t = " in err
    series = read_timeseries_csv(out / "timeseries.csv")
    assert 0.3 < series["z_m"][-1] < 0.4
    assert series["t_s"][-1] < 3.0
