"""``pam-axis identify force|volume|valve``: end to end on the shipped example files; bad data refused."""

from __future__ import annotations

import importlib.util
import os
import tomllib
from pathlib import Path

import numpy as np
import paper_bench
import pytest

from pam_axis.scenarios.cli import identify
from pam_axis.scenarios.cli.main import main
from pam_axis.scenarios.outputs.results import reserve_out_dir
from pam_axis.twin.identification import valve

REPO = Path(__file__).resolve().parents[2]
BENCH = REPO / "examples" / "bench"
FILES = {"force": "force.csv", "volume": "volume.csv", "valve": "valve_flow.csv"}
PNG = b"\x89PNG\r\n\x1a\n"


def _columns(path: Path) -> dict[str, np.ndarray]:
    header = path.read_text(encoding="utf-8").splitlines()[0].split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {c: data[:, i] for i, c in enumerate(header)}


def what_changed(made: Path, shipped: Path) -> str:
    """Say how a regenerated bench file differs from the shipped one: rows, columns, by how much."""
    a, b = _columns(made), _columns(shipped)
    if list(a) != list(b):
        return f"columns {list(a)} instead of {list(b)}"
    if len(a[next(iter(a))]) != len(b[next(iter(b))]):
        return f"{len(a[next(iter(a))])} rows instead of {len(b[next(iter(b))])}"
    moved = []
    for c in b:
        diff = np.abs(a[c] - b[c])
        if diff.max() > 0.0:
            rel = float(np.max(diff / np.maximum(np.abs(b[c]), 1e-300)))
            moved.append(f"{c}: {np.count_nonzero(diff)} rows, max {diff.max():.3g} ({100 * rel:.3g} %)")
    return "; ".join(moved) or "the same values, written differently"


def test_example_files_are_regenerated_exactly_by_their_script(tmp_path):
    spec = importlib.util.spec_from_file_location("make_bench_data", REPO / "examples" / "make_bench_data.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.make(tmp_path)  # the default seed
    for name in FILES.values():
        made, shipped = tmp_path / name, BENCH / name
        assert made.read_bytes() == shipped.read_bytes(), (
            f"examples/bench/{name} differs from what examples/make_bench_data.py makes now "
            f"({what_changed(made, shipped)}). These files are the product's own formulas on a known rig: a "
            "difference means a formula changed. Regenerate them only for a change of the physics that is "
            "meant (and say so in the commit), never to make this test pass."
        )


def test_a_changed_bench_file_is_described_by_column(tmp_path):
    shipped = BENCH / "valve_flow.csv"
    cols = _columns(shipped)
    cols["mass_flow_kg_s"] = cols["mass_flow_kg_s"] * np.where(cols["voltage_v"] < 5.0, 1.1, 1.0)
    made = paper_bench.write_csv(tmp_path / "valve_flow.csv", cols)
    text = what_changed(made, shipped)
    n_vent = int(np.count_nonzero(cols["voltage_v"] < 5.0))
    assert text.startswith(f"mass_flow_kg_s: {n_vent} rows, max ") and text.endswith("(10 %)")
    assert what_changed(shipped, shipped) == "the same values, written differently"


@pytest.mark.parametrize("what", list(FILES))
def test_identify_end_to_end_on_the_example_files(what, tmp_path, capsys):
    out = tmp_path / "out" / what
    assert main(["identify", what, str(BENCH / FILES[what]), "--out", str(out)]) == 0
    assert sorted(os.listdir(out)) == sorted(identify.OUTPUT_FILES)
    assert (out / "figure.png").read_bytes().startswith(PNG)
    assert (out / "figure.png").stat().st_size > 20_000
    tables = tomllib.loads((out / "identified.toml").read_text(encoding="utf-8"))
    report = (out / "report.md").read_text(encoding="utf-8")
    printed = capsys.readouterr().out
    assert f"wrote {out}/" in printed
    if what == "force":
        alpha = tables["muscle"]["force_alpha"]
        assert len(alpha) == 4 and len(tables["muscle"]["force_beta"]) == 5
        assert alpha[0] == pytest.approx(276.758, rel=0.01)  # fit B's alpha_0: F / p at zero contraction
    elif what == "volume":
        assert set(tables["muscle"]) == {"volume_a", "volume_b0", "volume_b1"}
        assert tables["muscle"]["volume_b0"] + tables["muscle"]["volume_b1"] * 1e5 == pytest.approx(1.0)
    else:
        assert tables["valve"]["sonic_conductance"] == pytest.approx(2.4e-8, rel=0.02)
        assert tables["valve"]["critical_ratio"] == pytest.approx(0.35, rel=0.02)
    assert f"identified from {BENCH / FILES[what]}" in report
    assert "| parameter | symbol | start value | identified value | standard error | unit |" in report


def _lines(name: str) -> list[str]:
    return (BENCH / FILES[name]).read_text(encoding="utf-8").splitlines()


def _force_one_level() -> list[str]:
    lines = _lines("force")
    level = lines[1].split(",")[1]
    return [lines[0]] + [",".join([x.split(",")[0], level, x.split(",")[2]]) for x in lines[1:]]


def _replace_cell(name: str, row: int, col: int, text: str) -> list[str]:
    lines = _lines(name)
    cells = lines[row].split(",")
    cells[col] = text
    lines[row] = ",".join(cells)
    return lines


BAD = {
    "missing column": (
        "force",
        lambda: [_lines("force")[0].replace("force_n", "load_n"), *_lines("force")[1:]],
        "missing column(s) force_n",
    ),
    "NaN": ("force", lambda: _replace_cell("force", 5, 2, "nan"), "line 6: force_n = nan is not finite"),
    "not a number": ("volume", lambda: _replace_cell("volume", 3, 2, "3.5e-4 cm3"), "is not a number"),
    "too few points": ("force", lambda: _lines("force")[:10], "needs at least 18 rows of data, has 9"),
    "no excitation (one pressure)": ("force", _force_one_level, "no excitation"),
    "negative contraction": ("force", lambda: _replace_cell("force", 2, 0, "-0.001"), "is negative"),
    "beyond max contraction": ("volume", lambda: _replace_cell("volume", 2, 0, "0.3"), "beyond the maximum"),
    "pressure in bar": (
        "force",
        lambda: (
            [_lines("force")[0]]
            + [
                ",".join([c.split(",")[0], str(float(c.split(",")[1]) / 1e5), c.split(",")[2]])
                for c in _lines("force")[1:]
            ]
        ),
        "looks like bar",
    ),
    "downstream above upstream": (
        "valve",
        lambda: _replace_cell("valve", 4, 2, "800000"),
        "above upstream_pa",
    ),
    "voltage out of range": ("valve", lambda: _replace_cell("valve", 4, 0, "11"), "outside 0..10 V"),
    "valve without excitation": (
        "valve",
        lambda: [x for x in _lines("valve") if x.startswith(("voltage", "5.0"))],
        "no excitation",
    ),
    "empty file": ("valve", lambda: [], "empty file"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_data_exit_2_one_line_nothing_written(case, tmp_path, capsys):
    what, make_lines, message = BAD[case]
    bench = tmp_path / "bench.csv"
    lines = make_lines()
    bench.write_text("\n".join(lines) + ("\n" if lines else ""), encoding="utf-8")
    out = tmp_path / "runs" / "out"
    assert main(["identify", what, str(bench), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("pam-axis: error: "), err
    assert message in err
    assert not (tmp_path / "runs").exists()
    assert sorted(os.listdir(tmp_path)) == ["bench.csv"]


@pytest.mark.parametrize(
    "argv, message",
    [
        (["force", str(BENCH / "force.csv"), "--degrees", "4,4"], "--degrees 4,4"),
        (["force", str(BENCH / "force.csv"), "--muscle-length-m", "-1"], "--muscle-length-m"),
        (["force", str(BENCH / "force.csv"), "--muscle-length-m", "0.5"], "beyond the maximum contraction"),
        (["valve", str(BENCH / "valve_flow.csv"), "--supply-pa", "5e4"], "--supply-pa"),
        (["volume", str(BENCH / "no-such-file.csv")], "cannot read"),
    ],
)
def test_bad_options_exit_2(argv, message, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["identify", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err
    assert not out.exists()


@pytest.fixture(scope="module")
def csv_valve_fit(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """Return the valve table identified from the shipped CSV bench file (fitted once for the module)."""
    out = tmp_path_factory.mktemp("csv_fit") / "b"
    assert main(["identify", "valve", str(BENCH / "valve_flow.csv"), "--out", str(out)]) == 0
    return tomllib.loads((out / "identified.toml").read_text(encoding="utf-8"))["valve"]


@pytest.mark.parametrize("suffix", [".parquet", ".mat"])
def test_bench_files_in_the_other_rig_formats_give_the_same_fit(suffix, csv_valve_fit, tmp_path, capsys):
    from pam_axis.tables import read_table, table_bytes

    table = read_table(BENCH / "valve_flow.csv", valve.COLUMNS)
    other = tmp_path / f"valve_flow{suffix}"
    other.write_bytes(table_bytes(table.columns, suffix))
    assert main(["identify", "valve", str(other), "--out", str(tmp_path / "a")]) == 0
    a = tomllib.loads((tmp_path / "a" / "identified.toml").read_text(encoding="utf-8"))["valve"]
    assert a == pytest.approx(csv_valve_fit, rel=1e-12, abs=0.0)  # abs=0: the 1e-8 conductance too


def test_used_out_directory_is_refused_and_left_alone(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine", encoding="utf-8")
    assert main(["identify", "force", str(BENCH / "force.csv"), "--out", str(out)]) == 2
    assert "not empty" in capsys.readouterr().err
    assert os.listdir(out) == ["keep.txt"]


def test_a_failing_writer_leaves_nothing(tmp_path):
    out = tmp_path / "new" / "out"

    def broken_figure(path: Path) -> None:
        path.write_bytes(b"half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"), reserve_out_dir(out) as reservation:
        identify.write_outputs(
            reservation, toml_text="x = 1\n", report_text="# r\n", draw_figure=broken_figure
        )
    assert not out.exists()
    assert os.listdir(tmp_path) == []  # the folder made for it is removed again
