"""``figure.png`` of each fit: the measured points with the fitted characteristic, after the paper's figures.

- force (Fig. 4): force over contraction, one colour per pressure level, points and fitted curves (clipped at
  0 N: a tendon cannot push), residuals below;
- volume (Fig. 3): volume over contraction per pressure level, points and fitted curves, residuals below;
- valve: mass flow over voltage (coloured by pressure ratio, fitted curves at a few ratios) and over the
  pressure ratio (one colour per voltage, the critical ratio b marked).

Drawn with matplotlib's object API on the Agg canvas (no display, no global pyplot state).
"""

from __future__ import annotations

import os

import numpy as np
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from pam_axis.twin.identification.bench import BenchData
from pam_axis.twin.identification.force import force_map
from pam_axis.twin.identification.result import FitResult
from pam_axis.twin.identification.valve import G_PER_S, PortPressures, valve_flow
from pam_axis.twin.identification.volume import CM3, volume_map
from pam_axis.twin.params import ATMOSPHERE_PA, BAR, Muscle, Valve

_POINT = dict(s=14, edgecolors="none", alpha=0.85, zorder=3)
#: Pressure readings closer than this belong to one level of the figure; a level spans at most LEVEL_BIN_PA.
LEVEL_GAP_PA = 0.1 * BAR
LEVEL_BIN_PA = 0.5 * BAR


def _figure(height_ratios: tuple[float, ...], title: str) -> tuple[Figure, np.ndarray]:
    fig = Figure(figsize=(8.0, 6.8), dpi=120, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(height_ratios), 1, sharex=True, gridspec_kw={"height_ratios": height_ratios})
    fig.suptitle(title)
    return fig, np.atleast_1d(axes)


def _levels(p: np.ndarray) -> list[np.ndarray]:
    """Return row masks of the pressure levels.

    Clusters of readings less than 0.1 bar apart; a cluster wider than 0.5 bar (a continuous sweep) is cut
    into 0.5 bar bins.
    """
    order = np.argsort(p)
    breaks = np.flatnonzero(np.diff(p[order]) > LEVEL_GAP_PA) + 1
    masks = []
    for group in np.split(order, breaks):
        values = p[group]
        bins = (
            np.floor((values - values.min()) / LEVEL_BIN_PA) if np.ptp(values) > LEVEL_BIN_PA else 0 * values
        )
        for b in np.unique(bins):
            mask = np.zeros(p.size, dtype=bool)
            mask[group[bins == b]] = True
            masks.append(mask)
    return masks


def _residual_axis(ax, x: np.ndarray, residuals: np.ndarray, colors: list, masks: list, unit: str) -> None:
    for mask, color in zip(masks, colors, strict=True):
        ax.scatter(x[mask], residuals[mask], color=color, **_POINT)
    ax.axhline(0.0, color="0.4", lw=0.8)
    ax.set_ylabel(f"residual [{unit.replace('^3', '$^3$')}]")
    ax.grid(True, alpha=0.3)


def force_figure(data: BenchData, result: FitResult, muscle: Muscle | None = None) -> Figure:
    """Fig. 4 style: force over contraction per pressure level, measured points and fitted curves."""
    muscle = muscle or Muscle()
    length = float(result.value("muscle", "length"))
    alpha, beta = result.value("muscle", "force_alpha"), result.value("muscle", "force_beta")
    dl, p, f = data["contraction_m"], data["pressure_pa"], data["force_n"]
    kappa_pct = 100.0 * dl / length
    masks = _levels(p)
    cmap = colormaps["viridis"]
    colors = [cmap(0.9 * i / max(len(masks) - 1, 1)) for i in range(len(masks))]
    fig, (ax, ax_r) = _figure((3.0, 1.0), f"{result.title}: measured points and fitted curves")
    grid = np.linspace(0.0, muscle.max_contraction * length, 201)
    for mask, color in zip(masks, colors, strict=True):
        level = float(np.mean(p[mask]))
        fitted = np.maximum(force_map(alpha, beta, grid, np.full_like(grid, level), length), 0.0)
        taut = fitted > 0.0
        ax.plot(
            100.0 * grid[taut] / length,
            fitted[taut],
            color=color,
            lw=1.4,
            label=f"{(level - ATMOSPHERE_PA) / BAR:.1f} bar",
        )
        ax.scatter(kappa_pct[mask], f[mask], color=color, **_POINT)
    ax.set_ylabel("muscle force $F_M$ [N]")
    ax.set_ylim(bottom=0.0)
    ax.grid(True, alpha=0.3)
    ax.legend(
        title="gauge pressure\n(points: measured,\nlines: eq. (7) fitted)",
        fontsize=7,
        title_fontsize=8,
        ncol=2,
        loc="upper right",
    )
    _residual_axis(ax_r, kappa_pct, result.residuals, colors, masks, result.residual_unit)
    ax_r.set_xlabel(f"contraction $\\Delta l_M / l_M$ [%]  ($l_M$ = {1e3 * length:.0f} mm)")
    ax_r.set_xlim(0.0, 100.0 * muscle.max_contraction)
    return fig


def volume_figure(data: BenchData, result: FitResult, muscle: Muscle | None = None) -> Figure:
    """Fig. 3 style: volume over contraction per pressure level, measured points and fitted curves."""
    muscle = muscle or Muscle()
    a = result.value("muscle", "volume_a")
    b0, b1 = result.value("muscle", "volume_b0"), result.value("muscle", "volume_b1")
    dl, p, v = data["contraction_m"], data["pressure_pa"], data["volume_m3"]
    masks = _levels(p)
    cmap = colormaps["plasma"]
    colors = [cmap(0.85 * i / max(len(masks) - 1, 1)) for i in range(len(masks))]
    fig, (ax, ax_r) = _figure((3.0, 1.0), f"{result.title}: measured points and fitted curves")
    top = max(muscle.max_contraction * muscle.length, float(dl.max()))
    grid = np.linspace(0.0, top, 201)
    for mask, color in zip(masks, colors, strict=True):
        level = float(np.mean(p[mask]))
        fitted = volume_map(a, b0, b1, grid, np.full_like(grid, level))
        ax.plot(1e3 * grid, fitted / CM3, color=color, lw=1.4, label=f"{level / BAR:.1f} bar")
        ax.scatter(1e3 * dl[mask], v[mask] / CM3, color=color, **_POINT)
    ax.set_ylabel("muscle volume $V_M$ [cm$^3$]")
    ax.grid(True, alpha=0.3)
    ax.legend(
        title="pressure (absolute)\n(points: measured,\nlines: eq. (5) fitted)",
        fontsize=7,
        title_fontsize=8,
        ncol=2,
        loc="lower right",
    )
    _residual_axis(ax_r, 1e3 * dl, result.residuals, colors, masks, result.residual_unit)
    ax_r.set_xlabel("contraction length $\\Delta l_M$ [mm]")
    ax_r.set_xlim(0.0, 1e3 * top)
    return fig


def valve_figure(
    data: BenchData, result: FitResult, valve: Valve | None = None, ports: PortPressures | None = None
) -> Figure:
    """Flow over voltage and over pressure ratio: measured points and the fitted valve model."""
    import dataclasses

    valve = valve or Valve()
    ports = ports or PortPressures.nominal()
    fitted = dataclasses.replace(valve, **{e.key: e.value for e in result.estimates if e.table == "valve"})
    u, up, down = data["voltage_v"], data["upstream_pa"], data["downstream_pa"]
    flow = data["mass_flow_kg_s"] / G_PER_S
    r = down / up
    fig = Figure(figsize=(8.0, 8.0), dpi=120, layout="constrained")
    FigureCanvasAgg(fig)
    ax_u, ax_r = fig.subplots(2, 1)
    fig.suptitle(
        f"Valve characteristic: measured flow and fitted ISO 6358 model\n"
        f"$C_{{max}}$ = {fitted.sonic_conductance:.4g} m$^3$/(s Pa), b = {fitted.critical_ratio:.3f}, "
        f"overlap {fitted.overlap:.3f} V, leakage {100 * fitted.leakage:.2f} %",
        fontsize=10,
    )

    # Flow over voltage: the choked rows, which give C(u) directly; the model at each upstream pressure.
    choked = r <= fitted.critical_ratio
    grid_u = np.linspace(0.0, valve.max_voltage, 1001)
    inset = ax_u.inset_axes((0.62, 0.07, 0.35, 0.4))
    ups = _upstream_groups(up)
    ucmap = colormaps["tab10"]
    for k, (pu, mask) in enumerate(ups):
        color = ucmap(k % 10)
        rows = mask & choked
        if not rows.any():
            continue
        ratio = float(np.median(r[rows]))
        span_u = grid_u[(grid_u >= u[rows].min()) & (grid_u <= u[rows].max())]
        model = (
            valve_flow(fitted, span_u, np.full_like(span_u, pu), np.full_like(span_u, ratio * pu), ports)
            / G_PER_S
        )
        for axis in (ax_u, inset):
            axis.scatter(u[rows], flow[rows], color=color, **_POINT)
            axis.plot(
                span_u,
                model,
                color=color,
                lw=1.2,
                label=f"{pu / BAR:.1f} bar, $p_{{down}}/p_{{up}}$ = {ratio:.2f}",
            )
    for axis in (ax_u, inset):
        axis.axvline(valve.closed_voltage, color="0.5", lw=0.8, ls=":")
        axis.grid(True, alpha=0.3)
    near = np.abs(u - valve.closed_voltage) <= 0.4
    span = max(float(np.max(np.abs(flow[near & choked]))) if np.any(near & choked) else 0.5, 0.05)
    inset.set_xlim(valve.closed_voltage - 0.4, valve.closed_voltage + 0.4)
    inset.set_ylim(-1.2 * span, 1.2 * span)
    inset.set_title("overlap and leakage", fontsize=7)
    inset.tick_params(labelsize=6)
    ax_u.set_xlabel("valve voltage $u_V$ [V]")
    ax_u.set_ylabel("mass flow into the muscle [g/s]")
    ax_u.set_title(
        "flow over voltage, choked rows ($p_{down}/p_{up} \\leq b$): points measured, lines fitted",
        fontsize=9,
    )
    ax_u.legend(fontsize=7, loc="upper left", title="upstream pressure", title_fontsize=7)

    # Flow over pressure ratio, one colour per (voltage, upstream pressure) group on the open stroke.
    groups = _voltage_groups(u, up, valve)
    vcmap = colormaps["viridis"]
    grid_r = np.linspace(0.0, 1.0, 401)
    for k, (volt, pu, mask) in enumerate(groups):
        color = vcmap(0.9 * k / max(len(groups) - 1, 1))
        ax_r.scatter(r[mask], flow[mask], color=color, **_POINT)
        p_down = grid_r * pu
        ok = p_down >= min(ports.exhaust_pa, float(np.min(down[mask])))
        model = (
            valve_flow(fitted, np.full(ok.sum(), volt), np.full(ok.sum(), pu), p_down[ok], ports) / G_PER_S
        )
        ax_r.plot(grid_r[ok], model, color=color, lw=1.2, label=f"{volt:.1f} V, {pu / BAR:.0f} bar")
    ax_r.axvline(fitted.critical_ratio, color="k", lw=0.9, ls="--")
    ax_r.text(
        fitted.critical_ratio,
        0.96,
        f" b = {fitted.critical_ratio:.3f}",
        transform=ax_r.get_xaxis_transform(),
        fontsize=8,
        va="top",
    )
    ax_r.axhline(0.0, color="0.5", lw=0.8)
    ax_r.set_xlim(0.0, 1.0)
    ax_r.set_xlabel("pressure ratio $p_{down}/p_{up}$")
    ax_r.set_ylabel("mass flow into the muscle [g/s]")
    ax_r.set_title("flow over pressure ratio (points: measured; lines: fitted model)", fontsize=9)
    ax_r.grid(True, alpha=0.3)
    ax_r.legend(
        fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5), title="voltage, upstream", title_fontsize=7
    )
    return fig


def _upstream_groups(up: np.ndarray) -> list[tuple[float, np.ndarray]]:
    """(mean upstream pressure, row mask) of the upstream pressure levels (readings within 0.1 bar)."""
    return [(float(np.mean(up[m])), m) for m in _levels(up)]


def _voltage_groups(u: np.ndarray, up: np.ndarray, valve: Valve, most: int = 8) -> list:
    """Up to ``most`` (voltage, upstream pressure, row mask) groups on the open stroke, spread out."""
    keys = np.round(u, 2), np.round(up / (0.25 * BAR)) * 0.25 * BAR
    groups = []
    for volt, pu in sorted(set(zip(*keys, strict=True))):
        if abs(volt - valve.closed_voltage) < 1.0:
            continue
        mask = (keys[0] == volt) & (keys[1] == pu)
        if np.count_nonzero(mask) >= 3:
            groups.append((float(volt), float(np.mean(up[mask])), mask))
    if len(groups) > most:
        pick = np.unique(np.linspace(0, len(groups) - 1, most).round().astype(int))
        groups = [groups[i] for i in pick]
    return groups


def save_figure(fig: Figure, path: str | os.PathLike[str]) -> None:
    """Write ``fig`` as PNG to ``path`` (atomically, as every figure: the run figure's writer)."""
    from pam_axis.scenarios.outputs.figure import plot_figure_atomic

    plot_figure_atomic(fig, path)
