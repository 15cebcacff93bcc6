"""The paper's bars on the closed loop (section 6): what every run is judged by, whatever the controller.

- max position error while moving <= 2 mm at the nominal carriage mass, <= 6 mm with 25 kg added (43 kg);
- max position error at rest (the reference held >= 0.5 s) <= 0.3 mm;
- max mean-pressure error while moving <= 1.1 bar, at rest <= 0.1 bar.

The metrics they apply to are those of :mod:`pam_axis.scenarios.outputs.metrics`; the sweep summary
(:mod:`pam_axis.scenarios.sweeps.summary`) reports the pass rates.
"""

from __future__ import annotations

__all__ = [
    "HEAVY_MASS_KG",
    "MOVING_BAR_HEAVY_M",
    "MOVING_BAR_M",
    "PRESSURE_MOVING_BAR_BAR",
    "PRESSURE_STEADY_BAR_BAR",
    "STEADY_BAR_M",
    "moving_bar_m",
]

#: Carriage mass from which the added-mass bar applies, kg (18 + 25 kg).
HEAVY_MASS_KG = 43.0
#: Max position error while moving, nominal mass, m.
MOVING_BAR_M = 2.0e-3
#: Max position error while moving with the added mass, m.
MOVING_BAR_HEAVY_M = 6.0e-3
#: Max position error at rest, m.
STEADY_BAR_M = 0.3e-3
#: Max mean-pressure error while moving, bar.
PRESSURE_MOVING_BAR_BAR = 1.1
#: Max mean-pressure error at rest, bar.
PRESSURE_STEADY_BAR_BAR = 0.1


def moving_bar_m(mass_kg: float) -> float:
    """Return the max moving position error allowed at this carriage mass, m."""
    return MOVING_BAR_HEAVY_M if mass_kg >= HEAVY_MASS_KG else MOVING_BAR_M
