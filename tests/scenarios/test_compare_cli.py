"""``pam-axis compare``: the overlay figure, the metrics table and the bad-input cases (exit 2, no files)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pam_axis.scenarios.cli.main import EXIT_BAD_INPUT, EXIT_OK, main
from pam_axis.scenarios.outputs.compare import TABLE_METRICS, load_runs, plot_compare
from pam_axis.scenarios.outputs.results import timeseries_to_csv


def make_run(root: Path, name: str, *, method: str = "paper", mass_est: bool = False, shift: float = 0.0,
             n: int = 200, metrics: dict | None = None, wobble: float = 1e-4) -> Path:  # fmt: skip
    """Write a small run directory as ``pam-axis run`` writes it."""
    d = root / name
    d.mkdir()
    t = np.arange(n) * 0.002
    z_ref = 0.1 * np.sin(t) + shift
    series = {
        "t_s": t,
        "z_m": z_ref + wobble * np.cos(7 * t),
        "z_ref_m": z_ref,
        "p_mean_pa": 4e5 + 100 * np.sin(3 * t),
        "p_mean_ref_pa": np.full(n, 4e5),
        "valve_left_v": 5 + np.sin(t),
        "valve_right_v": 5 - np.sin(t),
        "carriage_mass_hat_kg": 18.0 + t,
    }
    (d / "timeseries.csv").write_text(timeseries_to_csv(series))
    metrics = metrics or {"max_position_error_moving_m": 1e-4, "max_position_error_steady_m": float("nan"),
                          "nmpc_step_time_median_s": 5e-5, "diverged": False}  # fmt: skip
    (d / "metrics.json").write_text(json.dumps(metrics).replace("NaN", "null"))
    (d / "scenario.toml").write_text(
        f'name = "nominal"\n[plant]\ncarriage_mass_kg = 18.0\n[controller]\nmethod = "{method}"\n'
        f"mass_estimation = {'true' if mass_est else 'false'}\n"
    )
    return d


def test_compare_writes_figure_and_table(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    a = make_run(tmp_path, "a")
    b = make_run(tmp_path, "b", method="rti", mass_est=True)
    out = tmp_path / "cmp"
    assert main(["compare", str(a), str(b), "--out", str(out)]) == EXIT_OK
    assert sorted(p.name for p in out.iterdir()) == ["compare.png", "metrics.md"]
    table = (out / "metrics.md").read_text()
    assert "nominal, paper, 18 kg" in table and "nominal, rti + mass est., 18 kg" in table
    assert "| 0.100 |" in table  # max moving error in mm
    assert table in capsys.readouterr().out
    runs = load_runs([a, b])
    assert [r.mass_estimation for r in runs] == [False, True]


def _distinct_metrics(k: int) -> dict:
    """Metrics that differ from run to run in every column of the table (run k)."""
    out = {key: (k + 1) * 1.1e-4 * (i + 1) for i, (key, *_) in enumerate(TABLE_METRICS)}
    return {**out, "diverged": k == 1}


def test_every_row_and_column_of_the_table_is_its_own_run(tmp_path: Path) -> None:
    paths = [make_run(tmp_path, f"r{k}", metrics=_distinct_metrics(k)) for k in range(3)]
    out = tmp_path / "cmp"
    assert main(["compare", *map(str, paths), "--out", str(out)]) == EXIT_OK
    lines = (out / "metrics.md").read_text().splitlines()
    header = [c.strip() for c in lines[0].strip("|").split("|")]
    assert header == ["run", *(h for _, h, _, _ in TABLE_METRICS), "diverged"]
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in lines[2:]]
    assert len(rows) == 3
    for k, row in enumerate(rows):
        metrics = _distinct_metrics(k)
        assert row[0].endswith(f"[r{k}]")
        assert row[1:-1] == [format(metrics[key] * scale, spec) for key, _, scale, spec in TABLE_METRICS]
        assert row[-1] == ("yes" if k == 1 else "no")


def test_the_figure_draws_each_run_from_its_own_series(tmp_path: Path, monkeypatch) -> None:
    """Each run's curves in every panel are its own series (the runs differ), the mass panel only with it."""
    import pam_axis.scenarios.outputs.figure as figure_module

    drawn = {}

    def capture(fig, path):
        drawn["fig"] = fig
        Path(path).write_bytes(b"png")
        return Path(path)

    monkeypatch.setattr(figure_module, "plot_figure_atomic", capture)
    paths = [make_run(tmp_path, "a", wobble=1e-4), make_run(tmp_path, "b", wobble=3e-4, mass_est=True)]
    runs = load_runs(paths)
    plot_compare(runs, tmp_path / "cmp.png")
    axes = drawn["fig"].axes
    assert len(axes) == 5
    for i, run in enumerate(runs):
        s = run.series
        expected = [
            1e3 * (s["z_m"] - s["z_ref_m"]),
            (s["p_mean_pa"] - s["p_mean_ref_pa"]) / 1e5,
            s["valve_left_v"],
            s["valve_right_v"],
        ]
        for ax, want in zip(axes[:4], expected, strict=True):
            np.testing.assert_allclose(ax.lines[i].get_ydata(), want, rtol=1e-12)
            np.testing.assert_allclose(ax.lines[i].get_xdata(), s["t_s"], rtol=1e-12)
    assert len(axes[4].lines) == 1
    np.testing.assert_allclose(axes[4].lines[0].get_ydata(), runs[1].series["carriage_mass_hat_kg"])
    assert [t.get_text() for t in axes[0].get_legend().get_texts()] == [r.label for r in runs]


def test_same_settings_are_told_apart_by_directory(tmp_path: Path) -> None:
    runs = load_runs([make_run(tmp_path, "x1"), make_run(tmp_path, "x2")])
    assert runs[0].label.endswith("[x1]") and runs[1].label.endswith("[x2]")


@pytest.mark.parametrize(
    "case, message",
    [
        ("one", "at least two"),
        ("missing", "not a directory"),
        ("not_a_run", "no metrics.json"),
        ("twice", "given twice"),
        ("other_reference", "reference z_ref differs"),
        ("other_length", "sample times differ"),
        ("bad_csv", "lacks the columns"),
    ],
)
def test_bad_input_exits_2_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str, message: str
) -> None:
    a = make_run(tmp_path, "a")
    others = {
        "one": lambda: [],
        "missing": lambda: [tmp_path / "nope"],
        "not_a_run": lambda: [tmp_path],
        "twice": lambda: [a],
        "other_reference": lambda: [make_run(tmp_path, "b", shift=0.01)],
        "other_length": lambda: [make_run(tmp_path, "b", n=150)],
        "bad_csv": lambda: [make_run(tmp_path, "b")],
    }[case]()
    if case == "bad_csv":
        (others[0] / "timeseries.csv").write_text("t_s,z_m\n0.0,0.0\n0.002,0.0\n")
    out = tmp_path / "cmp"
    code = main(["compare", str(a), *map(str, others), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == EXIT_BAD_INPUT
    assert message in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_help_loads_no_heavy_dependency(tmp_path: Path) -> None:
    code = (
        "import sys\nfrom pam_axis.scenarios.cli.main import main\ntry:\n    main(['compare', '--help'])\n"
        "except SystemExit:\n    pass\n"
        "heavy = ('numba', 'mujoco', 'rerun', 'matplotlib', 'scipy')\n"
        "print('HEAVY', sorted(m for m in heavy if m in sys.modules))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    assert "HEAVY []" in proc.stdout
