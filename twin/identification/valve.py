"""Valve characteristic from ISO 6358-1 flow-bench data: the twin's valve model fitted to measured flows.

Columns: ``voltage_v``, ``upstream_pa``, ``downstream_pa`` (absolute, upstream >= downstream) and
``mass_flow_kg_s``, the flow at the working port, positive into the muscle. Each row is one steady operating
point of one valve:

- at ``voltage_v`` >= the closed voltage (filling) the path is supply -> working port: ``upstream_pa`` is the
  supply port's pressure and ``downstream_pa`` the working port's; the exhaust port is at ``exhaust_pa``;
- below it (venting) the path is working port -> exhaust: ``upstream_pa`` is the working port's pressure and
  ``downstream_pa`` the exhaust port's; the supply port is at ``supply_pa``.

The model is the twin's (:mod:`pam_axis.twin.physics.valve`): ISO 6358 flow through each path,
mdot = C rho_0 p_up sqrt(T_0 / T) Psi(p_down / p_up), with the opening
``C(u) = C_max sat((|u - u_0| - overlap) / (u_max - u_0 - overlap))`` and each port leaking at least
``leakage`` C_max, the net flow into the muscle being supply -> working port minus working port -> exhaust.
Fitted: C_max, the critical ratio b, the overlap and the leakage, by ``scipy.optimize.least_squares`` ("trf")
within the ranges :class:`~pam_axis.twin.params.Valve` accepts. The choked rows (p_down / p_up <= b) give C(u)
directly, the subsonic shape gives b, the rows near u_0 the overlap and the leakage.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from pam_axis.fields import field_spec
from pam_axis.twin.identification.bench import BenchData, read_bench
from pam_axis.twin.identification.result import (
    Estimate,
    FitResult,
    covariance_from_jacobian,
    separation_warnings,
    with_std_errors,
)
from pam_axis.twin.params import BAR, Supply, Valve

COLUMNS = ("voltage_v", "upstream_pa", "downstream_pa", "mass_flow_kg_s")
#: The fitted fields of :class:`~pam_axis.twin.params.Valve` and their symbols.
FITTED = (("sonic_conductance", "C_max"), ("critical_ratio", "b"), ("overlap", "u_ov"), ("leakage", "k_leak"))
#: Rows further than this from the closed voltage count as the open stroke, V.
OPEN_STROKE_V = 0.5
#: Flows are fitted and reported in g/s.
G_PER_S = 1e-3


@dataclasses.dataclass(frozen=True)
class PortPressures:
    """What a bench row does not give: the idle port's pressure (supply when venting, exhaust filling)."""

    supply_pa: float
    exhaust_pa: float
    temperature_k: float

    @classmethod
    def nominal(cls, supply: Supply | None = None) -> PortPressures:
        """Return the parameter set's supply and exhaust pressures and air temperature."""
        supply = supply or Supply()
        return cls(supply.supply_pressure, supply.exhaust_pressure, supply.temperature)


def read_valve_bench(path: str | Path, valve: Valve | None = None) -> BenchData:
    """Read and validate a flow-bench file (see the module docstring); raises ``BenchDataError``.

    Parameters
    ----------
    path : str or pathlib.Path
        The bench file.
    valve : Valve, optional
        The valve whose characteristic gives the start values (default nominal).
    """
    valve = valve or Valve()
    data = read_bench(path, COLUMNS, min_rows=2 * len(FITTED))
    u, up, down = data["voltage_v"], data["upstream_pa"], data["downstream_pa"]
    data.require(
        "voltage_v", (u >= 0.0) & (u <= valve.max_voltage), f"V is outside 0..{valve.max_voltage:g} V"
    )
    data.require("upstream_pa", up > 0.0, "Pa: pressures must be absolute and positive")
    data.require("downstream_pa", down > 0.0, "Pa: pressures must be absolute and positive")
    if up.max() < 100.0:
        raise data.error(f"upstream_pa goes up to {up.max():g}: that looks like bar; give Pa (absolute)")
    data.require(
        "downstream_pa", down <= up, "Pa is above upstream_pa (upstream is where the flow comes from)"
    )
    check_flow_sign(data, valve)
    open_u = u[np.abs(u - valve.closed_voltage) > OPEN_STROKE_V]
    n_open = len(np.unique(np.round(open_u, 3)))
    if n_open < 2:
        raise data.error(
            f"no excitation: {n_open} voltage(s) more than {OPEN_STROKE_V:g} V from the closed "
            f"{valve.closed_voltage:g} V; C_max and the overlap need at least 2"
        )
    r = down / up
    if np.ptp(r) < 0.05:
        raise data.error(
            f"no excitation: every row at the pressure ratio {np.median(r):.3f}; the flow bench must "
            "throttle the downstream side (ISO 6358-1)"
        )
    return data


def check_flow_sign(data: BenchData, valve: Valve) -> None:
    """Refuse a negated flow column: positive into the muscle, so filling rows mostly > 0, venting rows < 0.

    A column with the sign the other way round in both (or in the only kind measured) is refused.
    """
    u, flow = data["voltage_v"], data["mass_flow_kg_s"]
    filling = flow[u > valve.closed_voltage + OPEN_STROKE_V]
    venting = flow[u < valve.closed_voltage - OPEN_STROKE_V]
    wrong_fill = filling.size > 0 and 2 * np.count_nonzero(filling < 0.0) > filling.size
    wrong_vent = venting.size > 0 and 2 * np.count_nonzero(venting > 0.0) > venting.size
    measured = filling.size or venting.size
    if measured and (wrong_fill or not filling.size) and (wrong_vent or not venting.size):
        raise data.error(
            "mass_flow_kg_s has the wrong sign: filling rows (voltage above the closed "
            f"{valve.closed_voltage:g} V) must flow into the muscle (> 0), venting rows out of it (< 0); is "
            "the column negated?"
        )


def valve_flow(
    valve: Valve, u: np.ndarray, up: np.ndarray, down: np.ndarray, ports: PortPressures
) -> np.ndarray:
    """Compute the twin's net mass flow into the muscle at each bench row, kg/s."""
    from pam_axis.twin.physics.valve import conductances, muscle_mass_flow

    out = np.empty(len(u))
    for i, (ui, pu, pd) in enumerate(zip(u, up, down, strict=True)):
        c_fill, c_vent = conductances(
            ui, valve.sonic_conductance, valve.closed_voltage, valve.max_voltage, valve.overlap, valve.leakage
        )
        if ui >= valve.closed_voltage:  # supply (upstream) -> working port (downstream)
            p, supply, exhaust = pd, pu, ports.exhaust_pa
        else:  # working port (upstream) -> exhaust (downstream)
            p, supply, exhaust = pu, ports.supply_pa, pd
        out[i] = muscle_mass_flow(
            c_fill,
            c_vent,
            valve.critical_ratio,
            valve.reference_density,
            valve.reference_temperature,
            p,
            supply,
            exhaust,
            ports.temperature_k,
        )
    return out


def _bounds(valve: Valve) -> tuple[np.ndarray, np.ndarray]:
    """Return the ranges :class:`Valve` accepts for the fitted fields (open lower ends kept off the bound)."""
    declared = {f.name: field_spec(f) for f in dataclasses.fields(Valve)}
    lo, hi = [], []
    for name, _ in FITTED:
        bounds = declared[name].bounds  # type: ignore[union-attr]
        top = bounds.hi
        if name == "overlap":
            top = min(top, 0.5 * (valve.max_voltage - valve.closed_voltage))
        if name == "critical_ratio":
            top = min(top, 0.95)
        lo.append(bounds.lo + (1e-12 if bounds.lo_open else 0.0))
        hi.append(top)
    return np.array(lo), np.array(hi)


def fit_valve(data: BenchData, valve: Valve | None = None, ports: PortPressures | None = None) -> FitResult:
    """Least squares of the twin's valve model on validated flow-bench data; ``valve`` gives the start.

    Parameters
    ----------
    data : BenchData
        Validated flow-bench data (:func:`read_valve_bench`).
    valve : Valve, optional
        The valve whose characteristic gives the start values (default nominal).
    ports : PortPressures, optional
        The idle ports' pressures (default :meth:`PortPressures.nominal`).
    """
    from scipy.optimize import least_squares

    valve = valve or Valve()
    ports = ports or PortPressures.nominal()
    u, up, down = data["voltage_v"], data["upstream_pa"], data["downstream_pa"]
    measured = data["mass_flow_kg_s"] / G_PER_S
    start = np.array([getattr(valve, name) for name, _ in FITTED])
    lo, hi = _bounds(valve)
    x0 = np.clip(start, lo, hi)

    def with_values(x: np.ndarray) -> Valve:
        return dataclasses.replace(valve, **{name: float(v) for (name, _), v in zip(FITTED, x, strict=True)})

    def residual(x: np.ndarray) -> np.ndarray:
        return valve_flow(with_values(x), u, up, down, ports) / G_PER_S - measured

    sol = least_squares(residual, x0, bounds=(lo, hi), method="trf", x_scale="jac")
    residuals = -sol.fun
    cov, _ = covariance_from_jacobian(sol.jac, residuals)
    fitted = with_std_errors(
        [
            Estimate("valve", name, None, symbol, float(s), float(v), 0.0)
            for (name, symbol), s, v in zip(FITTED, start, sol.x, strict=True)
        ],
        cov,
    )
    identified = with_values(sol.x)
    warnings = separation_warnings(fitted, cov)
    warnings.extend(_coverage_warnings(identified, u, down / up))
    at_bound = [e.symbol for e, x, a, b in zip(fitted, sol.x, lo, hi, strict=True) if x <= a or x >= b]
    if at_bound:
        warnings.append(f"{', '.join(at_bound)} ended on the edge of the accepted range: check the data.")
    if not sol.success:
        warnings.append(f"The least-squares solver stopped without converging: {sol.message}")
    notes = (
        f"{len(data)} rows, voltage {u.min():.2f} .. {u.max():.2f} V, upstream {up.min() / BAR:.2f} .. "
        f"{up.max() / BAR:.2f} bar, pressure ratio {np.min(down / up):.3f} .. {np.max(down / up):.3f}.",
        f"Idle ports: supply {ports.supply_pa / BAR:g} bar when venting, exhaust "
        f"{ports.exhaust_pa / BAR:g} bar when filling; air at {ports.temperature_k:g} K.",
        "Residuals unweighted in g/s.",
        f"Solver: {sol.nfev} evaluations, {sol.message}",
    )
    return FitResult(
        characteristic="valve",
        title="Valve characteristic, ISO 6358 (sonic conductance, critical ratio, overlap, leakage)",
        files=(data.path,),
        estimates=tuple(fitted),
        covariance=cov,
        residuals=residuals,
        residual_unit="g/s",
        warnings=tuple(warnings),
        notes=notes,
    )


def _coverage_warnings(valve: Valve, u: np.ndarray, r: np.ndarray) -> list[str]:
    """Warnings where the bench did not visit the region that determines a parameter."""
    out = []
    stroke = np.abs(u - valve.closed_voltage)
    open_rows = stroke > valve.overlap + 0.05
    if np.count_nonzero(open_rows & (r > valve.critical_ratio + 0.05)) < 3:
        out.append(
            "Fewer than 3 subsonic rows (p_down / p_up above b) on the open stroke: b rests on little data."
        )
    if np.count_nonzero(open_rows & (r <= valve.critical_ratio)) < 3:
        out.append(
            "Fewer than 3 choked rows (p_down / p_up at or below b): C_max rests on the subsonic shape."
        )
    if np.count_nonzero(stroke <= valve.overlap) < 2:
        out.append("Fewer than 2 rows inside the overlap: the leakage rests on little data.")
    return out
