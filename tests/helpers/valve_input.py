"""The input u = R_L T_0 mdot that a valve gives at a voltage and a muscle pressure (the plant's formulas)."""

from __future__ import annotations

from pam_axis.twin.params import Supply, Valve
from pam_axis.twin.physics.valve import conductances, muscle_mass_flow


def valve_input(valve: Valve, supply: Supply, voltage: float, p: float) -> float:
    """Return R_L T_0 mdot of ``valve`` fed from ``supply`` at ``voltage`` (V) and pressure ``p`` (Pa)."""
    c_fill, c_vent = conductances(
        voltage,
        valve.sonic_conductance,
        valve.closed_voltage,
        valve.max_voltage,
        valve.overlap,
        valve.leakage,
    )
    mdot = muscle_mass_flow(
        c_fill,
        c_vent,
        valve.critical_ratio,
        valve.reference_density,
        valve.reference_temperature,
        p,
        supply.supply_pressure,
        supply.exhaust_pressure,
        supply.temperature,
    )
    return supply.gas_constant * supply.temperature * mdot
