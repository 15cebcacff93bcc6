"""Bench files for the identification tests, made from the paper's equations as :mod:`paper_model` has them.

The shipped example files (``examples/make_bench_data.py``) are made with the product's own formulas, so a
fit of them cannot tell a wrong formula from a right one: both sides carry the same mistake. These are made
from :mod:`paper_model` (eq. (5), eq. (7) in the datasheet form, ISO 6358 per path), which imports none of the
product's formulas; only the parameter values are shared.

The grids and the noise are the example script's; the flow is computed per path from the three port
pressures, so that

- on the filling rows the working port (downstream) runs from 1.05 bar to 0.95 of the supply: most rows are
  subsonic, and the vent port's leakage flows against a working port above the exhaust;
- on the venting rows the exhaust port (downstream) is throttled well above the atmosphere (1.05..6.65 bar
  at a 7 bar working port, 1.0..3.8 bar at 4 bar), the supply port at its nominal 7 bar: the measured
  downstream pressure decides the vent flow, and the fill port's leakage flows against the working port.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import paper_model as pm

from pam_axis.twin.params import ATMOSPHERE_PA, BAR, Muscle, PlantParameters, Valve

#: The rig's valve and muscle (those of ``examples/make_bench_data.py``).
RIG_VALVE = Valve(sonic_conductance=2.4e-8, critical_ratio=0.35, overlap=0.1, leakage=0.01)
RIG_MUSCLE = Muscle.with_force_map("measured")
RIG = dataclasses.replace(PlantParameters(), valve=RIG_VALVE, muscle=RIG_MUSCLE)
TAUT_N = 20.0


def signed_flow(params: PlantParameters, conductance: float, p1: float, p2: float) -> float:
    """ISO 6358 mass flow from port 1 to port 2 (negative when it goes the other way), kg/s."""
    if p1 >= p2:
        return pm.iso6358(params, conductance, p1, p2)
    return -pm.iso6358(params, conductance, p2, p1)


def bench_flow(
    params: PlantParameters, voltage: float, upstream: float, downstream: float, idle: float | None = None
) -> float:
    """Net mass flow into the muscle at one flow-bench row, kg/s.

    Filling (``voltage`` at or above the closed voltage): supply ``upstream`` -> working port ``downstream``,
    the exhaust port at ``idle`` (default: the parameter set's exhaust). Venting: working port ``upstream``
    -> exhaust port ``downstream``, the supply port at ``idle`` (default: the parameter set's supply).
    """
    c_fill, c_vent = pm.port_conductances(params, voltage)
    if voltage >= params.valve.closed_voltage:
        supply, work = upstream, downstream
        exhaust = params.supply.exhaust_pressure if idle is None else idle
    else:
        work, exhaust = upstream, downstream
        supply = params.supply.supply_pressure if idle is None else idle
    return signed_flow(params, c_fill, supply, work) - signed_flow(params, c_vent, work, exhaust)


def valve_bench(rng: np.random.Generator, params: PlantParameters = RIG) -> dict[str, np.ndarray]:
    """ISO 6358-1 flow bench: 7 bar supply filling, 7 and 4 bar working port venting, the script's noise."""
    steps = np.array([0.0, 0.05, 0.1, 0.15, 0.2, 0.3, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5, 5.0])
    ratios = np.array([0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.85, 0.9, 0.95])
    rows = []
    for u in np.concatenate([5.0 + steps, 5.0 - steps[1:]]):
        for p_up_set in (7e5,) if u >= 5.0 else (7e5, 4e5):
            for r in ratios:
                p_down_set = r * p_up_set
                if p_down_set < ATMOSPHERE_PA:
                    continue
                p_up = p_up_set + rng.normal(0.0, 1e3)
                p_down = p_down_set + rng.normal(0.0, 1e3)
                mdot = bench_flow(params, float(u), p_up, p_down)
                noise = rng.normal(0.0, 0.005 * abs(mdot) + 2e-6)
                rows.append((u, p_up + rng.normal(0.0, 500.0), p_down + rng.normal(0.0, 500.0), mdot + noise))
    data = np.array(rows)
    return {
        "voltage_v": data[:, 0],
        "upstream_pa": data[:, 1],
        "downstream_pa": data[:, 2],
        "mass_flow_kg_s": data[:, 3],
    }


def force_bench(rng: np.random.Generator, params: PlantParameters = RIG) -> dict[str, np.ndarray]:
    """Tensile bench, 0..25 % contraction, 0.5..6 bar gauge, taut points only, 5 N load-cell noise."""
    lm = params.muscle.length
    rows = []
    for gauge_bar in np.arange(0.5, 6.01, 0.5):
        for kappa in np.arange(0.0, 0.2501, 0.01):
            p_true = ATMOSPHERE_PA + gauge_bar * BAR + rng.normal(0.0, 2e3)
            dl_true = kappa * lm + rng.normal(0.0, 2e-5)
            f_true = pm.force(params, dl_true, p_true)
            if f_true < TAUT_N:
                continue
            rows.append((kappa * lm, p_true + rng.normal(0.0, 500.0), f_true + rng.normal(0.0, 5.0)))
    data = np.array(rows)
    return {"contraction_m": data[:, 0], "pressure_pa": data[:, 1], "force_n": data[:, 2]}


def volume_bench(rng: np.random.Generator, params: PlantParameters = RIG) -> dict[str, np.ndarray]:
    """Volume bench (water displacement), 0..25 % contraction, 1..6 bar gauge, 1.5 cm^3 noise."""
    rows = []
    for gauge_bar in np.arange(1.0, 6.01, 1.0):
        for kappa in np.arange(0.0, 0.2501, 0.02):
            dl = kappa * params.muscle.length
            p_true = ATMOSPHERE_PA + gauge_bar * BAR + rng.normal(0.0, 2e3)
            if pm.force(params, dl, p_true) < TAUT_N:
                continue
            v = pm.volume(params, dl, p_true)
            rows.append((dl, p_true + rng.normal(0.0, 500.0), v + rng.normal(0.0, 1.5e-6)))
    data = np.array(rows)
    return {"contraction_m": data[:, 0], "pressure_pa": data[:, 1], "volume_m3": data[:, 2]}


def write_csv(path: Path, columns: dict[str, np.ndarray]) -> Path:
    """Write ``columns`` as a bench file (full precision), returning ``path``."""
    names = list(columns)
    lines = [",".join(names)] + [
        ",".join(repr(float(columns[c][i])) for c in names) for i in range(len(columns[names[0]]))
    ]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def make(out: Path, seed: int) -> dict[str, Path]:
    """Write ``force.csv``, ``volume.csv`` and ``valve_flow.csv`` into ``out``; returns them by name."""
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    benches = {"force.csv": force_bench, "volume.csv": volume_bench, "valve_flow.csv": valve_bench}
    return {name: write_csv(out / name, bench(rng)) for name, bench in benches.items()}
