"""The sweep summary: the bars as defined, pass rates, worst cases and the figure, from constructed rows."""

from __future__ import annotations

import math
from pathlib import Path

from pam_axis.scenarios.sweeps.spec import parse_spec
from pam_axis.scenarios.sweeps.summary import (
    BARS,
    FIGURE_FILE,
    SUMMARY_FILE,
    check_bar,
    moving_bar_m,
    pass_rates,
    passed,
    render_summary,
    write_summary,
)


def row(sample: int, mass: float, moving_mm: float, steady_mm: float = 0.1, p_moving: float = 0.5,
        p_steady: float = 0.05, error: str | None = None, diverged: bool = False) -> dict:  # fmt: skip
    return {
        "sample": sample,
        "seed": sample,
        "carriage_mass_kg": mass,
        "max_position_error_moving_m": moving_mm * 1e-3,
        "max_position_error_steady_m": steady_mm * 1e-3,
        "max_mean_pressure_error_moving_bar": p_moving,
        "max_mean_pressure_error_steady_bar": p_steady,
        "diverged": diverged,
        "error": error,
    }


def test_the_moving_bar_is_2_mm_below_43_kg_and_6_mm_from_43_kg() -> None:
    assert moving_bar_m(18.0) == moving_bar_m(42.99) == 2e-3
    assert moving_bar_m(43.0) == moving_bar_m(60.0) == 6e-3
    moving = BARS[0]
    assert check_bar(row(0, 42.9, 2.5), moving) is False
    assert check_bar(row(0, 43.0, 5.9), moving) is True
    assert check_bar(row(0, 18.0, 2.0), moving) is True  # the bar itself passes


def test_each_bar_limit() -> None:
    assert not passed(row(0, 18.0, 1.0, steady_mm=0.31))
    assert not passed(row(0, 18.0, 1.0, p_moving=1.11))
    assert not passed(row(0, 18.0, 1.0, p_steady=0.11))
    assert passed(row(0, 18.0, 1.0, steady_mm=0.3, p_moving=1.1, p_steady=0.1))


def test_failed_runs_fail_every_bar_and_unmeasured_metrics_count_neither_way() -> None:
    rows = [
        row(0, 18.0, 1.0),
        row(1, 18.0, 1.0, steady_mm=math.nan, p_steady=math.nan),  # too short to reach a steady phase
        row(2, 18.0, math.nan, error="t = 3.1000 s: carriage past the end stop", diverged=True),
        row(3, 30.0, 2.5),
    ]
    assert [check_bar(rows[1], bar) for bar in BARS] == [True, None, True, None]
    assert all(check_bar(rows[2], bar) is False for bar in BARS)
    rates = pass_rates(rows)
    assert rates["position error, moving"] == (2, 4)
    assert rates["position error, steady"] == (2, 3)
    assert rates["all"] == (2, 4)


def test_summary_lists_pass_rates_worst_cases_and_the_grid(tmp_path: Path) -> None:
    spec = parse_spec({"name": "g", "grid": {"carriage_mass_kg": [18.0, 30.0, 43.0, 45.0]}})
    rows = [
        row(0, 18.0, 1.2),
        row(1, 30.0, 2.6),
        row(2, 43.0, math.nan, error="t = 5.0000 s: non-finite plant state", diverged=True),
        row(3, 45.0, 4.0),
    ]
    text = render_summary(spec, rows)
    assert (
        "| position error, moving | <= 2 mm (m_C < 43 kg), <= 6 mm (m_C >= 43 kg) | 2 / 4 (50.0 %) |" in text
    )
    assert "**2 / 4 (50.0 %)**" in text
    worst = text.split("## Worst", 1)[1].split("## By", 1)[0]
    lines = [line for line in worst.splitlines() if line.startswith("| ") and line[2].isdigit()]
    # the diverged run first, then by error relative to its bar: 2.6 / 2 mm before 4.0 / 6 mm
    assert [line.split(" | ")[0] for line in lines[:3]] == ["| 2", "| 1", "| 3"]
    assert "diverged: t = 5.0000 s: non-finite plant state" in lines[0]
    grid = text.split("## By carriage_mass_kg", 1)[1]
    assert grid.count("\n| ") >= 5  # header + four samples
    write_summary(tmp_path, spec, rows)
    assert (tmp_path / SUMMARY_FILE).read_text() == text
    assert (tmp_path / FIGURE_FILE).read_bytes()[:4] == b"\x89PNG"


def test_drawn_masses_get_a_pass_rate_per_mass_band() -> None:
    spec = parse_spec(
        {"name": "mc", "monte_carlo": {"samples": 6, "carriage_mass_kg": {"uniform": [18.0, 43.0]}}}
    )
    rows = [row(i, m, e) for i, (m, e) in enumerate([(18.5, 1.0), (19.0, 2.5), (21.0, 1.5), (33.0, 3.0),
                                                     (34.0, 1.9), (43.5, 5.0)])]  # fmt: skip
    text = render_summary(spec, rows)
    band = text.split("## By carriage mass", 1)[1]
    assert "| 15 .. 20 | 2 | 1 | 2.50 |" in band
    assert "| 20 .. 25 | 1 | 1 | 1.50 |" in band
    assert "| 30 .. 35 | 2 | 1 | 3.00 |" in band
    assert "| 40 .. 45 | 1 | 1 | 5.00 |" in band
    assert "| 25 .. 30 |" not in band  # empty bands are left out
