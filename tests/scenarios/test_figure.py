"""The run figure: what it draws (units of Fig. 6/7), the PNG it writes, and clear errors for bad input."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest

from pam_axis.scenarios.outputs.figure import build_figure, plot_run


def series(n: int = 400) -> dict[str, np.ndarray]:
    t = np.arange(n) * 2e-3
    z_ref = 0.33 * np.sin(2.0 * t)
    return {
        "t_s": t,
        "z_m": z_ref + 1.5e-3 * np.cos(9.0 * t),
        "z_ref_m": z_ref,
        "p_mean_pa": 4e5 + 0.4e5 * np.sin(5.0 * t),
        "p_mean_ref_pa": np.full(n, 4e5),
    }


def png_size(path: Path) -> tuple[int, int]:
    """Width and height from the PNG signature and IHDR chunk."""
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG file"
    assert head[12:16] == b"IHDR"
    return struct.unpack(">II", head[16:24])


def test_figure_draws_trajectories_in_m_and_bar_and_errors_in_mm_and_bar() -> None:
    s = series()
    fig = build_figure(s, title="nominal")
    ax_z, ax_p, ax_ez, ax_ep = fig.axes
    assert [ax.get_ylabel() for ax in fig.axes] == [
        "$z$ [m]",
        "$p_M$ [bar abs]",
        "$e_z$ [mm]",
        "$e_{p_M}$ [bar]",
    ]
    desired, actual = ax_z.get_lines()
    np.testing.assert_allclose(desired.get_ydata(), s["z_ref_m"])
    np.testing.assert_allclose(actual.get_ydata(), s["z_m"])
    np.testing.assert_allclose(ax_p.get_lines()[0].get_ydata(), 4.0)
    np.testing.assert_allclose(ax_ez.get_lines()[0].get_ydata(), 1e3 * (s["z_m"] - s["z_ref_m"]))
    np.testing.assert_allclose(ax_ep.get_lines()[0].get_ydata(), (s["p_mean_pa"] - 4e5) / 1e5)
    for ax in fig.axes:
        np.testing.assert_allclose(ax.get_lines()[0].get_xdata(), s["t_s"])
    assert ax_ez.get_shared_x_axes().joined(ax_z, ax_ep)
    assert fig.get_suptitle() == "nominal"
    texts = [t.get_text() for t in ax_ez.texts]
    assert texts == ["max |e| = 1.5 mm"]


def test_plot_run_writes_a_png_of_sensible_size_atomically(tmp_path: Path) -> None:
    target = tmp_path / "figure.png"
    target.write_bytes(b"old")
    assert plot_run(series(), target, title="nominal") == target
    width, height = png_size(target)
    assert 800 <= width <= 2000 and 800 <= height <= 2000
    assert target.stat().st_size > 20_000  # four panels of lines, not an empty canvas
    assert [p.name for p in tmp_path.iterdir()] == ["figure.png"]  # no temporary file left


def test_plot_run_writes_pdf_and_svg(tmp_path: Path) -> None:
    assert plot_run(series(), tmp_path / "f.pdf").read_bytes()[:5] == b"%PDF-"
    assert b"<svg" in plot_run(series(), tmp_path / "f.svg").read_bytes()[:2000]


def test_missing_directory_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="does not exist"):
        plot_run(series(), tmp_path / "nowhere" / "figure.png")
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize(
    ("name", "message"),
    [("figure.xyz", "must end in one of"), ("adir.png", "is a directory"), ("figure", "must end")],
)
def test_bad_path_is_a_clear_error(tmp_path: Path, name: str, message: str) -> None:
    (tmp_path / "adir.png").mkdir()
    with pytest.raises(ValueError, match=message):
        plot_run(series(), tmp_path / name)
    assert [p.name for p in tmp_path.iterdir()] == ["adir.png"]


def test_bad_series_is_rejected_and_an_existing_figure_kept(tmp_path: Path) -> None:
    target = tmp_path / "figure.png"
    target.write_bytes(b"old")
    s = series()
    del s["p_mean_ref_pa"]
    with pytest.raises(ValueError, match="p_mean_ref_pa"):
        plot_run(s, target)
    s = series()
    s["z_m"] = s["z_m"][:-1]
    with pytest.raises(ValueError, match="one length"):
        plot_run(s, target)
    with pytest.raises(ValueError, match="at least 2"):
        plot_run({k: v[:1] for k, v in series().items()}, target)
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["figure.png"]


def test_events_are_marked_on_every_panel() -> None:
    fig = build_figure(series(), events=[(0.3, "start carriage_mass = 43 kg"), (0.6, "end valve_stuck")])
    for ax in fig.axes:
        marks = [line.get_xdata()[0] for line in ax.get_lines() if line.get_linestyle() == ":"]
        assert marks == [0.3, 0.6]
    assert [t.get_text() for t in fig.axes[0].texts] == ["start carriage_mass = 43 kg", "end valve_stuck"]


def test_fixed_layout_keeps_every_label_inside_the_figure_and_off_the_other_panels() -> None:
    s = series()
    s["p_mean_pa"] = s["p_mean_pa"] * 30.0  # wide tick labels (e.g. 120.0) on the pressure panel
    fig = build_figure(s, title="nominal: m_C = 18 kg at start", events=[(0.3, "payload +25 kg")])
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    width, height = fig.bbox.width, fig.bbox.height
    ax_z, ax_p, ax_ez, ax_ep = fig.axes
    heights = [ax.get_position().height for ax in fig.axes]
    assert heights[0] == pytest.approx(1.5 * heights[1]) and heights[1:] == pytest.approx([heights[1]] * 3)
    texts = [ax.yaxis.label for ax in fig.axes] + [ax_ep.xaxis.label, fig.get_suptitle() and fig._suptitle]
    texts += [
        t.label1
        for ax in fig.axes
        for t in ax.yaxis.get_major_ticks()
        if min(ax.get_ylim()) <= t.get_loc() <= max(ax.get_ylim())  # the ticks drawn
    ]
    texts += [ax.title if ax.get_title() else ax._left_title for ax in (ax_z, ax_ez)]
    for text in texts:
        box = text.get_window_extent(renderer)
        assert box.x0 >= 0 and box.y0 >= 0 and box.x1 <= width and box.y1 <= height, text.get_text()
    legend = fig.legends[0].get_window_extent(renderer)
    assert legend.y0 > ax_z.get_window_extent(renderer).y1  # above the top panel, not over the curves
    assert [t.get_text() for t in fig.legends[0].get_texts()] == ["desired", "actual"]
    title_ez = ax_ez._left_title.get_window_extent(renderer)
    assert title_ez.y0 >= ax_ez.get_window_extent(renderer).y1
    assert title_ez.y1 <= ax_p.get_window_extent(renderer).y0  # the lower title clear of the panel above
    # the shared time axis is labelled on the bottom panel only
    assert [ax.xaxis.get_major_ticks()[0].label1.get_visible() for ax in fig.axes] == [
        False,
        False,
        False,
        True,
    ]
